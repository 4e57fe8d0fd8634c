"""Offline datasets for Section 4.2: made locally with the shipped behaviour policies, or read from D4RL/Minari.

``from tinyoraac import data`` gives the functions a user needs, from the files below, each of which imports
only the ones above it in this list:

    policies.py   the behaviour policies' form (linear or a small MLP) and their files in tinyoraac/policies/
    ars.py        training them: Augmented Random Search (``python -m tinyoraac.behavior train``)
    ship.py       picking and shipping an ARS run's snapshots, and ``python -m tinyoraac.behavior``
    schema.py     a dataset's keys, ``validate`` and ``relabel`` (a fresh realization of the stochastic reward)
    tradeoff.py   does a risky step pay in the mean and cost in the tail? does the riskier behaviour?
    stats.py      ``describe``, episode returns, the appendix's behaviour estimate, the threshold rule
    readers.py    ``load_hdf5`` and ``load_minari``: real D4RL / Minari files, relabelled
    generate.py   ``make`` a dataset by rolling out the behaviour policies; ``load`` / ``save`` / ``read`` files
    cli.py        ``python -m tinyoraac.data {list, make NAME|all|paper, info NAME, table, calibrate}``

    ds = data.load("hopper-medium")            # made (about a minute) and cached on first use
    ds["observations"], ds["actions"], ds["rewards"], ds["next_observations"], ds["terminals"], ds["timeouts"]
"""
from ..envs.mujoco import dataset_spec  # noqa: F401
from .cli import main  # noqa: F401
from .generate import DEFAULT_SIZE, GENERATOR_VERSION, NOISE, dataset_path, load, make, read, save  # noqa: F401
from .readers import load_hdf5, load_minari  # noqa: F401
from .schema import relabel, validate  # noqa: F401
from .stats import behavior_estimate, calibrate_threshold, describe, episode_ends, episode_returns, markdown_table  # noqa: F401,E501
