"""The algorithms of Table 1: their rows, their agents, and how one offline run's settings become the agent's config.

``ALGORITHMS`` is an open registry (``register``): ``oraac`` (any distortion), ``o-d4pg``, ``raac`` and ``vae`` (the
O-RAAC family, ``oraac.AGENT`` configured by ``oraac.Config.ALGOS``), ``o-wcpg`` (``baselines.wcpg``), ``bear``
(``baselines.bear``) and ``behavior`` (no agent: the dataset's own estimate, Appendix "Behavior policies"). Every
agent trains with the same loop (``training.loop.train``), from the config its entry builds out of the run's
``offline.OfflineConfig``: the budget of its preset (``BUDGETS``), its seed, and its own defaults.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable

from .. import distortions, oraac
from ..agent import Agent
from ..baselines import bear, wcpg

# The CPU budget found by the study in docs/results.md ("The CPU budget"); "paper" is the Appendix's. The paper's critic merge
# n = 16 with B = 128 (``--set critic_merge=16 --set batch_size=128``) halves Table 1's sweep but did not keep its
# results (docs/speed.md: "What would halve the sweep"), so it is not the default.
BUDGETS = {
    "cpu": {"steps": 6_000, "agent": dict(gamma=0.9, mu=0.05, vae_hidden=(256, 256))},
    "paper": {"steps": 200_000, "agent": {}},
}


@dataclass(frozen=True)
class Algorithm:
    label: str                       # its row in Table 1
    agent: Agent | None              # None: nothing is trained (the behaviour policy's own estimate)
    config: Callable | None = None   # OfflineConfig -> the agent's config (also checks it when a run is set up)


ALGORITHMS: dict[str, Algorithm] = {}


def register(name: str, label: str, agent: Agent | None, config: Callable | None = None) -> None:
    """Add an algorithm to ``python -m tinyoraac.offline --algo NAME`` and to the table."""
    ALGORITHMS[name] = Algorithm(label, agent, config)


def config_class(name: str) -> type:
    """The agent Config whose fields ``--set KEY=VALUE`` may give to algorithm ``name``: its agent's own (O-RAAC's
    for the behaviour, which trains nothing, and for a name that is not registered: the run's check names it)."""
    algorithm = ALGORITHMS.get(name)
    return algorithm.agent.Config if algorithm and algorithm.agent else oraac.Config


def config_classes() -> tuple:
    """Every registered algorithm's agent Config, once each, O-RAAC's first (a sweep's ``--agent`` takes any field)."""
    return tuple(dict.fromkeys([oraac.Config] + [config_class(n) for n in ALGORITHMS]))


def _settings(cfg, first: dict, last: dict) -> dict:
    """A run's agent settings: its preset's budget and sizes, seed, steps and evaluation period, then ``first``,
    the run's own overrides (``cfg.agent``), then ``last`` (what the algorithm fixes)."""
    r = cfg.resolved()
    return {**BUDGETS[cfg.preset]["agent"], "seed": cfg.seed, "steps": r["steps"], **first,
            "eval_every": r["eval_every"], **cfg.agent, **last}


def _preset(cfg) -> str:
    return "paper" if cfg.preset == "paper" else "cpu"


def oraac_config(cfg, variant: str) -> oraac.Config:
    """The oraac.Config of a run of the family (sizes from the preset, the variant, the overrides)."""
    last = {"distortion": cfg.distortion} if variant in ("oraac", "raac") else {}
    if variant == "raac":
        last["lam"] = 1.0
    return oraac.Config.preset(_preset(cfg), variant, **_settings(cfg, {"lam": cfg.resolved()["lam"]}, last))


def owcpg_config(cfg) -> wcpg.Config:
    """The wcpg.Config of an O-WCPG run: the same budget, γ, μ, λ and sizes as O-RAAC's rows."""
    return wcpg.Config.preset(_preset(cfg), "o-wcpg", **_settings(cfg, {"lam": cfg.resolved()["lam"]}, {}))


def bear_config(cfg) -> bear.Config:
    """The bear.Config of a run: the run's budget, γ and μ; the authors' kernel per task."""
    kernel = "gaussian" if cfg.dataset.startswith("walker2d") else "laplacian"  # authors' readme: walker / hopper
    return bear.Config.preset(_preset(cfg), **_settings(cfg, {"kernel": kernel}, {}))


for _name, _label in (("oraac", "O-RAAC"), ("o-d4pg", "O-D4PG"), ("raac", "RAAC"), ("vae", "VAE")):
    register(_name, _label, oraac.AGENT, functools.partial(oraac_config, variant=_name))
register("o-wcpg", "O-WCPG", wcpg.AGENT, owcpg_config)
register("bear", "BEAR", bear.AGENT, bear_config)
register("behavior", "Behavior", None)


def label(cfg) -> str:
    """The Table 1 row of a run: ``O-RAAC_0.1``, ``O-RAAC_0.25``, ``O-RAAC_CPW``, ``O-D4PG``, ..."""
    base = ALGORITHMS[cfg.algo].label
    if cfg.algo != "oraac":
        return base
    spec = distortions.label(cfg.distortion)
    return {"cvar:0.1": "O-RAAC_0.1", "cvar:0.25": "O-RAAC_0.25", "cpw:0.71": "O-RAAC_CPW",
            "cpw": "O-RAAC_CPW"}.get(spec, f"O-RAAC[{spec}]")
