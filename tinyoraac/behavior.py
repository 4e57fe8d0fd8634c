"""``python -m tinyoraac.behavior {train, show}``: train and ship the behaviour policies (ARS) of the datasets.

The code is ``tinyoraac/data/ars.py`` (training) and ``tinyoraac/data/ship.py`` (choosing and saving snapshots,
and this command line); the training names are ``from tinyoraac.data import ars``.

    python -m tinyoraac.behavior train hopper --seed 0            # hopper-medium.npz, hopper-expert.npz
    python -m tinyoraac.behavior show hopper-knob                 # the metadata of a shipped policy

The run is saved every 10 iterations in ``OUT/checkpoints/NAME-sSEED``; after Ctrl-C the same command with
``--resume`` continues it.
"""
from .data.ship import main

if __name__ == "__main__":
    raise SystemExit(main())
