"""One offline MuJoCo run of Section 5.2: train on a dataset, select a checkpoint, evaluate, write results.

    python -m tinyoraac.offline --dataset hopper-medium --algo oraac --distortion cvar:0.1 --seed 0

The evaluation protocol (Appendix "MuJoCo"), stated once here and tested in ``tests/test_offline.py``:
  * every ``eval_every`` gradient steps the deterministic policy runs ``eval_episodes`` (20) episodes of the
    stochastic-reward environment, batched (``evaluate.rollouts``: one policy call per time step for all of
    them), on the same episode seeds at every checkpoint, so that checkpoints are compared on equal terms;
  * like the paper, the checkpoint with the best CVaR_0.1 of those 20 episodes is **selected**;
  * the selected and the **final** policies are then evaluated on ``final_episodes`` (100) *fresh* episodes
    (other seeds: the selection's luck does not carry into the reported numbers), so the reader sees what
    the selection adds;
  * metrics: CVaR_0.1 (empirical Acerbi, ``metrics.cvar``: defined for any number of episodes), mean return,
    duration (steps per episode), risky steps per episode and the fraction of risky steps.

Algorithms are an open registry (``register``): ``oraac`` (any distortion), ``o-d4pg``, ``raac``, ``vae`` and
``behavior`` (the dataset's own estimate, Appendix "Behavior policies"); later files add theirs the same way.
The run writes ``OUT/results.json`` (config, history, metrics), ``OUT/selected.npz`` and ``OUT/final.npz``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import checkpoint, data, evaluate, nn, oraac
from .envs.mujoco import dataset_spec, make_env
from .evaluate import EVAL_SEED, FINAL_SEED  # the episode seeds of the protocol
from .utils import DivergenceError, TinyOraacError, TrainingInterrupted, parse_settings, write_json


@dataclass
class OfflineConfig:
    """One (dataset, algorithm, seed) run. ``None`` fields take the per-dataset default of ``defaults``."""
    dataset: str = "hopper-medium"         # dataset name (python -m tinyoraac.data list)
    algo: str = "oraac"                    # algorithm (see ALGORITHMS)
    distortion: str = "cvar:0.1"           # risk distortion of oraac / raac (any spec, or file.py:function)
    seed: int = 0                          # seed of training and evaluation
    preset: str = "cpu"                    # network sizes: "cpu" (minutes) or "paper" (Appendix, hours)
    steps: int | None = None               # gradient steps (None: the preset's budget)
    eval_every: int | None = None          # gradient steps between evaluations (None: steps / 20)
    eval_episodes: int = 20                # episodes per training-time evaluation (paper: 20)
    final_episodes: int = 100              # episodes of the final evaluation (paper: 100)
    lam: float | None = None               # λ (None: 0.5 for halfcheetah-medium-paper, else 0.25)
    data_size: int = data.DEFAULT_SIZE     # transitions of the dataset
    data_seed: int = 0                     # seed the dataset was made with
    agent: dict = field(default_factory=dict)  # further oraac.Config overrides, e.g. {"gamma": 0.9}

    def __post_init__(self):
        dataset_spec(self.dataset)  # raises with the list of names
        if self.algo not in ALGORITHMS:
            raise TinyOraacError(f"unknown algorithm {self.algo!r}; choose one of {sorted(ALGORITHMS)}")
        if self.preset not in BUDGETS:
            raise TinyOraacError(f"unknown preset {self.preset!r}; choose one of {sorted(BUDGETS)}")
        if self.eval_episodes < 1 or self.final_episodes < 1:
            raise TinyOraacError("eval_episodes and final_episodes must be at least 1")
        if ALGORITHMS[self.algo].config:  # every agent setting and the distortion, before any data is made
            try:
                ALGORITHMS[self.algo].config(self)
            except TypeError as e:
                raise TinyOraacError(f"a setting in {sorted(self.agent)} is not one of {self.algo}'s: {e}") from None

    @property
    def default_lam(self) -> float:
        """The paper's λ for this dataset (Appendix "Hyperparameters"): 0.5 for HalfCheetah-medium, else 0.25.

        On the trade-off design's halfcheetah-medium λ = 0.5 lets the actor leave the data (the cheetah stands
        still; docs/datasets.md), so 0.5 applies to the paper-penalty data only."""
        return 0.5 if self.dataset == "halfcheetah-medium-paper" else 0.25

    def resolved(self) -> dict:
        """Every setting of the run, with the defaults filled in (what results.json records), and the dataset's
        design (risk spec, behaviour policies): a run on a redesigned dataset of the same name is another run."""
        steps = self.steps or BUDGETS[self.preset]["steps"]
        lam = self.lam if self.lam is not None else self.default_lam
        spec = dataset_spec(self.dataset)
        design = {"risk": spec.risk.to_dict(), "policies": [list(p) for p in spec.policies],
                  "switch": spec.switch, "speeds": list(spec.speeds)}
        return {**dataclasses.asdict(self), "steps": steps, "lam": lam,
                "eval_every": self.eval_every or max(1, steps // 20), "design": design}

    def agent_config(self) -> oraac.Config:
        """The oraac.Config of this run (sizes from the preset, the algorithm's variant, the overrides)."""
        r = self.resolved()
        variant = ALGORITHMS[self.algo].variant or "oraac"
        kw = {**BUDGETS[self.preset]["agent"], "seed": self.seed, "steps": r["steps"], "lam": r["lam"],
              "eval_every": r["eval_every"], **self.agent}
        if variant in ("oraac", "raac"):
            kw["distortion"] = self.distortion
        if variant == "raac":
            kw["lam"] = 1.0
        return oraac.Config.preset("paper" if self.preset == "paper" else "cpu", variant, **kw)


# The CPU budget found by the study in README ("Offline MuJoCo"); "paper" is the Appendix's.
BUDGETS = {
    "cpu": {"steps": 6_000, "agent": dict(gamma=0.9, mu=0.05, vae_hidden=(256, 256))},
    "paper": {"steps": 200_000, "agent": {}},
}


# ---------------------------------------------------------------------------------------------------------------
# The algorithm registry
# ---------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Algorithm:
    label: str                 # its row in Table 1
    train: Callable | None     # (OfflineConfig, dataset, evaluate, **checkpointing) -> history {"log", "evals",
                               #   "state", "best"}; checkpointing = checkpoint_dir, checkpoint_every, resume
    act: Callable | None       # (state, s (n, S)) -> actions (n, A)
    variant: str | None = None  # for the O-RAAC family: the oraac.Config.ALGOS entry
    config: Callable | None = None  # OfflineConfig -> the agent's own config (checked when the run is set up)


ALGORITHMS: dict[str, Algorithm] = {}


def register(name: str, label: str, train: Callable | None, act: Callable | None, variant: str | None = None,
             config: Callable | None = None):
    """Add an algorithm to ``python -m tinyoraac.offline --algo NAME`` and to the table."""
    ALGORITHMS[name] = Algorithm(label, train, act, variant, config)


def _train_family(cfg: OfflineConfig, ds: dict, evaluate_fn, **checkpointing) -> dict:
    return oraac.train(cfg.agent_config(), ds, evaluate=evaluate_fn, progress=True, **checkpointing)


for _name, _label in (("oraac", "O-RAAC"), ("o-d4pg", "O-D4PG"), ("raac", "RAAC"), ("vae", "VAE")):
    register(_name, _label, _train_family, oraac.act, variant=_name, config=OfflineConfig.agent_config)
register("behavior", "Behavior", None, None)

from . import bear, owcpg  # noqa: E402  the baselines of issue 7, in their own files
register("o-wcpg", "O-WCPG", owcpg.train_offline, owcpg.act, config=owcpg.offline_config)
register("bear", "BEAR", bear.train_offline, bear.act, config=bear.offline_config)


# ---------------------------------------------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------------------------------------------
def evaluate_policy(dataset: str, act: Callable, episodes: int, seed: int, record: bool = False) -> dict:
    """Batched episodes of the dataset's stochastic-reward env; the metrics of the protocol (and the rollouts)."""
    res = evaluate.evaluate(lambda: make_env(dataset), act, episodes=episodes, seed=seed, record=record)
    out = evaluate.summary(res)
    out["risky_fraction"] = float(res["risky"].sum() / max(res["lengths"].sum(), 1))
    return (out, res) if record else out


def risk_histogram(ds: dict, obs=None, bins: int = 60) -> dict:
    """Histogram of the risk variable (signed: velocity, or pitch) of the dataset's next states and, given
    rollout observations ``obs`` (n, L+1, S; NaN-padded), of the states a policy visits, on the same bins.
    The data for the paper's figure "medium_hist"; the safe region is ``x ≤ threshold`` (|x| for pitch)."""
    risk = ds["metadata"]["risk"]
    index = risk["index"]
    x_data = np.asarray(ds["next_observations"])[:, index]
    lo, hi = np.quantile(x_data, [0.001, 0.999])
    thr = risk["threshold"]
    lo, hi = min(lo, -1.25 * thr) if risk["two_sided"] else min(lo, 0.75 * thr), max(hi, 1.25 * thr)
    edges = np.linspace(lo, hi, bins + 1)
    out = {"edges": edges, "data": np.histogram(np.clip(x_data, lo, hi), edges)[0],
           "threshold": risk["threshold"], "two_sided": risk["two_sided"], "variable": risk.get("name", "")}
    if obs is not None:
        x = np.asarray(obs)[:, 1:, index].ravel()            # (n·L,) the states reached by the steps
        out["policy"] = np.histogram(np.clip(x[np.isfinite(x)], lo, hi), edges)[0]
    return out


def label(cfg: OfflineConfig) -> str:
    """The Table 1 row of a run: ``O-RAAC_0.1``, ``O-RAAC_0.25``, ``O-RAAC_CPW``, ``O-D4PG``, ..."""
    base = ALGORITHMS[cfg.algo].label
    if cfg.algo != "oraac":
        return base
    spec = str(cfg.distortion)
    return {"cvar:0.1": "O-RAAC_0.1", "cvar:0.25": "O-RAAC_0.25", "cpw:0.71": "O-RAAC_CPW",
            "cpw": "O-RAAC_CPW"}.get(spec, f"O-RAAC[{spec}]")


def run(cfg: OfflineConfig, out: str | Path | None = None, dataset: dict | None = None,
        checkpoint_every: int = 1000, resume: str | bool = "auto") -> dict:
    """Train, select, evaluate; write ``out/results.json`` and parameters if ``out`` is given. Returns results.

    With ``out``, the settings go to ``out/run.json`` and the training state to ``out/checkpoint.npz`` every
    ``checkpoint_every`` steps (and on Ctrl-C). A folder holding a checkpoint of the same settings continues
    from it with identical results; with ``resume="auto"`` a checkpoint of other settings is replaced (with a
    message), with ``resume=True`` it is an error.
    """
    t0 = time.time()
    ds = dataset if dataset is not None else data.load(cfg.dataset, size=cfg.data_size, seed=cfg.data_seed)
    algo = ALGORITHMS[cfg.algo]
    results = {"config": cfg.resolved(), "label": label(cfg), "dataset": {k: ds["metadata"].get(k) for k in
                                                                          ("name", "env_id", "risk", "size")}}
    if algo.train is None:  # the behaviour policy: the dataset's own estimate
        est = data.behavior_estimate(ds, np.random.default_rng(cfg.seed))
        horizon = ds["metadata"]["horizon"]
        results["selected"] = results["final"] = {"cvar_0.1": est["cvar_0.1"]["mean"], "mean": est["mean"]["mean"],
                                                  "duration": float(horizon), "estimate": est}
    else:
        def evaluate_fn(act_fn):
            return evaluate_policy(cfg.dataset, act_fn, cfg.eval_episodes, EVAL_SEED + 1000 * cfg.seed)
        if out is not None:
            write_json(Path(out) / "run.json", cfg.resolved())
        kw = dict(checkpoint_dir=out, checkpoint_every=checkpoint_every if out is not None else 0)
        try:
            history = algo.train(cfg, ds, evaluate_fn, resume=bool(resume) and out is not None, **kw)
        except checkpoint.CheckpointMismatch as e:
            if resume != "auto":
                raise
            print(f"tinyoraac: {e}; starting this run afresh", file=sys.stderr)
            history = algo.train(cfg, ds, evaluate_fn, resume=False, **kw)
        state, best = history["state"], history["best"]
        final_seed = FINAL_SEED + 1000 * cfg.seed
        results["final"] = evaluate_policy(cfg.dataset, lambda s: algo.act(state, s), cfg.final_episodes, final_seed)
        selected = dataclasses.replace(state, params=best["params"]) if best else state
        results["selected"], rollouts = evaluate_policy(cfg.dataset, lambda s: algo.act(selected, s),
                                                        cfg.final_episodes, final_seed, record=True)
        results["risk_histogram"] = risk_histogram(ds, rollouts["obs"])
        results["selected"]["step"] = best["step"] if best else state.step
        results["evals"], results["log"] = history["evals"], history["log"]
        if out is not None:
            for name, st in (("final", state), ("selected", selected)):
                nn.save(Path(out) / f"{name}.npz", {"params": st.params, "s_mean": st.s_mean, "s_std": st.s_std})
    results["runtime_s"] = time.time() - t0
    if out is not None:
        write_json(Path(out) / "results.json", results)
    return results


def saved_config(folder) -> OfflineConfig:
    """The settings a run saved in ``folder/run.json``; an error if its dataset has been redesigned since."""
    try:
        saved = json.loads((Path(folder) / "run.json").read_text())
    except OSError:
        raise TinyOraacError(f"{folder}: no run.json there; is it a run folder?") from None
    design = saved.pop("design", None)
    cfg = OfflineConfig(**saved)
    if design is not None and json.loads(json.dumps(cfg.resolved()["design"])) != design:
        raise TinyOraacError(f"{folder} was trained on an earlier design of {cfg.dataset} (risk or behaviour "
                             f"policies differ from the registry's); start a new run in another folder")
    return cfg


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m tinyoraac.offline", description=__doc__.splitlines()[0])
    p.add_argument("--dataset", default="hopper-medium", help="dataset name (python -m tinyoraac.data list)")
    p.add_argument("--algo", default="oraac", help=f"one of {sorted(ALGORITHMS)}")
    p.add_argument("--distortion", default="cvar:0.1", help="spec (cvar:0.1, cpw:0.71, file.py:fn, module:fn)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default="cpu", help=f"one of {sorted(BUDGETS)}")
    p.add_argument("--steps", type=int, default=None, help="gradient steps (default: the preset's)")
    p.add_argument("--eval-every", type=int, default=None, help="steps between evaluations (default steps/20)")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--final-episodes", type=int, default=100)
    p.add_argument("--lam", type=float, default=None, help="λ (default: the paper's per dataset)")
    p.add_argument("--data-size", type=int, default=data.DEFAULT_SIZE)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a field of the algorithm's Config, e.g. --set gamma=0.9 (repeatable)")
    p.add_argument("--out", default=None, help="output folder (default runs/offline/DATASET/ALGO/seedN)")
    p.add_argument("--checkpoint-every", type=int, default=1000, help="save the training state every N steps")
    p.add_argument("--resume", default=None, metavar="DIR", help="continue the interrupted run saved in DIR")
    a = p.parse_args(argv)
    try:
        agent = parse_settings(a.set, "a setting of the algorithm's Config")
    except TinyOraacError as e:
        p.error(str(e))
    try:
        cfg = saved_config(a.resume) if a.resume else OfflineConfig(
            dataset=a.dataset, algo=a.algo, distortion=a.distortion, seed=a.seed, preset=a.preset, steps=a.steps,
            eval_every=a.eval_every, eval_episodes=a.eval_episodes, final_episodes=a.final_episodes, lam=a.lam,
            data_size=a.data_size, agent=agent)
        out = a.resume or a.out or f"runs/offline/{a.dataset}/{label(cfg)}/seed{a.seed}"
        if a.resume and not checkpoint.exists(a.resume):
            raise TinyOraacError(f"--resume {a.resume}: no checkpoint there ({checkpoint.FILE} missing)")
        res = run(cfg, out, checkpoint_every=a.checkpoint_every, resume=True if a.resume else "auto")
    except (TinyOraacError, DivergenceError) as e:
        raise SystemExit(f"error: {e}")
    except TrainingInterrupted as e:
        print(f"\n{e}", file=sys.stderr)
        raise SystemExit(130)
    for key in ("selected", "final"):
        m = res[key]
        print(f"{key:>8}: CVaR_0.1 {m['cvar_0.1']:8.1f}  mean {m['mean']:8.1f}  duration {m['duration']:6.1f}"
              + (f"  risky fraction {m['risky_fraction']:.3f}" if "risky_fraction" in m else "")
              + (f"  (step {m['step']})" if "step" in m else ""))
    print(f"wrote {out}/results.json ({res['runtime_s']:.0f} s)")


if __name__ == "__main__":
    main()
