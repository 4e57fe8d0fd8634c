"""What the learning core uses but a student need not read first: spec strings of distortions (``specs``), how a
checked distortion is pickled and copied (``pickling``), the standard normal without SciPy (``normal``), the fused
dense layer (``fused``, a speed trick behind ``nn.FUSED``), the agents' chunked Adam (``chunked_adam``, ``nn.Adam``'s
numbers, faster) and the process-wide settings of the entry points (``process``). docs/architecture.md says where
each is used."""
