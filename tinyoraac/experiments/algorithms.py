"""The algorithms of Table 1: their rows, their agents, and the agent config of one offline run.

``ALGORITHMS`` is an open registry (``register``): ``oraac`` (any distortion), ``o-d4pg``, ``raac`` and ``vae`` (the
O-RAAC family, ``oraac.AGENT`` in the variants of ``oraac.Config.ALGOS``), ``o-wcpg`` (``baselines.wcpg``), ``bear``
(``baselines.bear``) and ``behavior`` (no agent: the dataset's own estimate, Appendix "Behavior policies"). Every
agent trains with the same loop (``training.loop.train``) from the config ``agent_config`` makes: the agent's preset
(``Config.preset``: ``"cpu"`` is Table 1's recipe, with its λ per environment, ``"paper"`` the Appendix's), its
variant, the run's seed, what the dataset asks for (``defaults``: the paper's λ on halfcheetah-medium-paper, BEAR's
kernel), the run's own settings, what the variant fixes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from .. import distortions, oraac
from ..agent import Agent
from ..baselines import bear, wcpg
from ..utils import TinyOraacError


@dataclass(frozen=True)
class Algorithm:
    label: str                       # its row in Table 1
    agent: Agent | None              # None: nothing is trained (the behaviour policy's own estimate)
    variant: str | None = None       # the agent's variant (a key of its Config.ALGOS)
    defaults: Callable = lambda dataset, preset: {}   # (dataset, preset) -> settings a run takes unless given
    fixed: dict = field(default_factory=dict)   # settings of the variant that a run cannot change


ALGORITHMS: dict[str, Algorithm] = {}


def register(name: str, label: str, agent: Agent | None, variant: str | None = None,
             defaults: Callable = lambda dataset, preset: {}, fixed: dict | None = None) -> None:
    """Add an algorithm to ``python -m tinyoraac.offline --algo NAME`` and to the table."""
    ALGORITHMS[name] = Algorithm(label, agent, variant, defaults, fixed or {})


def default_lam(dataset: str, preset: str = "cpu") -> float:
    """The λ an O-RAAC run on ``dataset`` takes at ``preset`` unless it gives its own (``agent_config``'s): the
    paper's 0.5 on halfcheetah-medium-paper (Appendix "Hyperparameters", ``_lam``), else the preset's
    (``PerturbationConfig.ENVIRONMENTS``: at Table 1's recipe 0.1, and 0.05 on Hopper; 0.25 at ``"paper"`` and
    ``"cpu-6k"``).

    docs/critic.md's "Which recipe" measures the recipe's λ, and docs/results.md's "λ ablation on the trade-off
    data" the previous recipe's: there λ = 0.5's final checkpoints fell below the behaviour on halfcheetah-medium
    and λ = 0.05 was the best on both datasets measured."""
    return agent_config("oraac", dataset, 0, preset).lam


def agent_config(algo: str, dataset: str, seed: int, preset: str = "cpu", settings: dict | None = None):
    """The agent config of an offline run of ``algo`` on ``dataset``: the agent's ``preset``, the variant, the seed,
    the dataset's defaults, ``settings`` (the run's own: ``--set``, ``--steps``, ``--lam`` ...) and the variant's
    fixed settings, in that order. An offline run evaluates every steps / 20 unless ``settings`` say otherwise.
    None for an algorithm that trains nothing (the behaviour)."""
    algorithm, settings = ALGORITHMS[algo], dict(settings or {})
    if algorithm.agent is None:
        if settings:
            raise TinyOraacError(f"{algo} trains nothing: it takes no agent settings, got {sorted(settings)}")
        return None
    Config = algorithm.agent.Config
    if "seed" in settings and settings["seed"] != seed:
        raise TinyOraacError(f"the agent's seed {settings['seed']} is not the run's {seed}: give the seed once")
    kw = {"seed": seed, **algorithm.defaults(dataset, preset), **settings, **algorithm.fixed}
    if "eval_every" not in settings:
        kw["eval_every"] = max(1, kw.get("steps", Config.preset(preset, algorithm.variant).steps) // 20)
    try:
        return Config.preset(preset, algorithm.variant, dataset, **kw)
    except TypeError as e:   # a setting the agent does not have
        raise TinyOraacError(f"a setting in {sorted(settings)} is not one of {algo}'s: {e}") from None


def config_class(name: str) -> type:
    """The agent Config whose fields ``--set KEY=VALUE`` may give to algorithm ``name``: its agent's own (O-RAAC's
    for the behaviour, which trains nothing, and for a name that is not registered: the run's check names it)."""
    algorithm = ALGORITHMS.get(name)
    return algorithm.agent.Config if algorithm and algorithm.agent else oraac.Config


def config_classes() -> tuple:
    """Every registered algorithm's agent Config, once each, O-RAAC's first (a sweep's ``--set`` takes any field)."""
    return tuple(dict.fromkeys([oraac.Config] + [config_class(n) for n in ALGORITHMS]))


def _lam(dataset: str, preset: str) -> dict:
    """halfcheetah-medium-paper's λ (the paper's 0.5); the other datasets take their preset's."""
    return {"lam": 0.5} if dataset == "halfcheetah-medium-paper" else {}


def _kernel(dataset: str, preset: str) -> dict:
    """BEAR's kernel per task (the authors' readme: gaussian for Walker2d, laplacian for Hopper)."""
    return {"kernel": "gaussian" if dataset.startswith("walker2d") else "laplacian"}


for _name, _label in (("oraac", "O-RAAC"), ("o-d4pg", "O-D4PG"), ("vae", "VAE")):
    register(_name, _label, oraac.AGENT, _name, _lam)
register("raac", "RAAC", oraac.AGENT, "raac", fixed={"lam": 1.0})
register("o-wcpg", "O-WCPG", wcpg.AGENT, "o-wcpg", _lam)
register("bear", "BEAR", bear.AGENT, None, _kernel)
register("behavior", "Behavior", None)


def label(algo: str, agent_config=None) -> str:
    """The Table 1 row of a run: ``O-RAAC_0.1``, ``O-RAAC_0.25``, ``O-RAAC_CPW``, ``O-D4PG``, ..."""
    base = ALGORITHMS[algo].label
    if algo != "oraac":
        return base
    spec = distortions.label(agent_config.distortion)
    return {"cvar:0.1": "O-RAAC_0.1", "cvar:0.25": "O-RAAC_0.25", "cpw:0.71": "O-RAAC_CPW",
            "cpw": "O-RAAC_CPW"}.get(spec, f"O-RAAC[{spec}]")
