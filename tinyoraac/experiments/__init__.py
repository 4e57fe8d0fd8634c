"""The paper's experiments as importable functions (the commands ``python -m tinyoraac.car`` ... call them):
Table 2 on the car (``car``, and its exact analysis ``car_exact``), one offline MuJoCo run (``offline``, its
algorithms in ``algorithms``), the Table 1 sweep (``table``), the CPU-budget study (``budget``) and O-WCPG's
return distributions (``owcpg``)."""
