"""tinyoraac: O-RAAC (Urpí, Curi & Krause, ICLR 2021) in NumPy and autograd, for teaching.

Read the paper's components first, at the top of the package: ``distortions`` (the risk distortion β, eq. 6-7),
``critic`` (the IQN critic and its loss, eq. 2-4), ``vae`` (the behaviour policy, eq. 9-10), ``actor`` (the
perturbation actor, eq. 8) and ``oraac`` (Algorithm 1: the O-RAAC update). They use ``nn`` (MLPs, Adam, Polyak),
``metrics`` (CVaR) and ``agent`` (what every agent implements). Then: ``baselines/`` (WCPG, O-WCPG, BEAR),
``training/`` (the offline and online loops, populations, checkpoints, rollouts), ``experiments/`` (Tables 1 and
2), ``plots/``, ``envs/`` and ``coursework/``. The commands are the files ``car``, ``car_exact``, ``offline``,
``table``, ``budget``, ``owcpg`` and ``behavior`` here (``python -m tinyoraac.car``), and the packages ``data``
(the datasets: ``python -m tinyoraac.data``) and ``coursework``.
docs/architecture.md draws the layers.
"""
from .envs import ids

__version__ = "0.1.0"

ids.install()  # gymnasium ids (tinyoraac/Car-v0, tinyoraac/HopperMediumRisky-v5, ...) without importing NumPy now
