"""Every figure, the only package that imports matplotlib. Figures take plain data (arrays, dicts of results) and
never run or load anything: the experiments and the notebooks call them. ``car``: Table 2's figures (the names
below are the car's, ``tinyoraac.plots.trajectories``); ``offline``: Table 1's and the datasets'."""
from .car import policy_trace, quantile_functions, return_histograms, trajectories  # noqa: F401
from .common import close  # noqa: F401
