"""The paper's Table 2 (Section 4.1, off-policy car), RAAC vs D4PG vs WCPG.

Trains each algorithm on several seeds with ``training.online.train`` (all seeds of an algorithm as one
``training.population``, in a worker process of its own: one update for all seeds, each seed's numbers bit for
bit those of a run alone), evaluates every final (deterministic) policy on ``eval_episodes`` episodes with
``training.evaluate``, and prints CVaR_0.1, Mean, Risky Steps and Total Steps as mean (std) over seeds beside
the paper's. Writes ``OUT/results.json`` and three figures;
``trace_every`` > 0 also records, every that many environment steps, each run's policy a(x = 1, v) and its greedy
episode (``trace``), and plots them against training time (``policy_trace.png``). The command is
``python -m tinyoraac.car`` (``tinyoraac/car.py``). A run that diverges stops as it would alone; the others train
to the end, and ``run`` then raises :class:`Diverged`, which carries their results (the command prints and writes
them, then names the diverged runs in one line).

Columns, as in the paper (see ``envs/car.py`` for the conventions that reproduce them): CVaR_0.1 and Mean of the
undiscounted episode return; Risky Steps = time points of the trajectory s_0..s_T with v > 1; Total Steps =
time points s_0..s_T, i.e. T + 1 for an episode of T steps (full throttle: 13 and 24).
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import multiprocessing as mp
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import distortions, oraac
from ..baselines import wcpg
from ..envs import car as car_env
from ..lib import fields, process
from ..lib.fields import setting
from ..metrics import mean_std
from ..training import checkpoint, evaluate, online, population
from ..utils import DivergenceError, Progress, TinyOraacError, check_seeds, write_json

NAMES = {"raac": "RAAC", "d4pg": "D4PG", "wcpg": "WCPG"}
# The car's algorithms: name -> (agent, its variant, what the car fixes); each agent's Config is its "car" preset
#   RAAC  IQN critic, actor maximising CVaR_0.1 of Z (any distortion), no VAE     oraac.Config.preset("car", "raac")
#   D4PG  RAAC with the neutral distortion: IQN critic, mean actor                   (Barth-Maron et al. 2018)
#   WCPG  Gaussian critic (mean and second moment), actor on the Gaussian CVaR_0.1  wcpg.Config.preset("car", "wcpg")
ALGOS = {"raac": (oraac.AGENT, "raac", {}), "d4pg": (oraac.AGENT, "raac", {"distortion": "neutral"}),
         "wcpg": (wcpg.AGENT, "wcpg", {})}
METRICS = ("cvar_0.1", "mean", "risky_steps", "total_steps")
S_MEAN = np.array([1.25, 1.0], np.float32)   # fixed state scales: (x − 1.25)/1.25 and (v − 1)/0.1, so that the
S_STD = np.array([1.25, 0.1], np.float32)    # networks resolve the speed limit v = 1 (a fine within 0.05 of it)
TAU = np.linspace(0.005, 0.995, 100, dtype=np.float32)  # levels of the quantile-function figure
TRACE_X, TRACE_V = 1.0, np.linspace(0.0, 1.6, 17)       # the policy trace records a(x = 1, v) on this v grid

# How the three agents are trained on the car (docs/car.md, "The training recipe"). The paper leaves all of it
# open; each choice removes one obstacle measured in docs/car.md. The agents' part is their "car" preset: the
# paper's actor rate 1e-4, μ = 0.05 (the goal's value reaches the start in ~20 hops), B = 64, rewards × 0.01, raw
# states (scaled here: S_MEAN, S_STD), for RAAC and D4PG 16 quantile levels and κ = 0.01 in scaled reward units.
# The quantile Huber loss is quadratic for |δ| < κ, where it fits *expectiles*: with κ = 1 (100 reward units)
# every TD error of the car is there and the fines' tail, the one thing RAAC needs, disappears (on a 10-step chain
# of Bernoulli fines the learned quantiles span 26 instead of 96 reward units; at κ = 0.01 the true ones). The
# loop's part (``online.OnlineConfig``):
RECIPE = dict(
    warmup_mode="prefix",   # every warm-up episode, and half the later ones, start with ``drive_to_random_speed``
    prefix_prob=0.5,
    explore_len=40,         # ... and end 40 steps after it: many short episodes, every speed covered
    n_step=20,              # 20-step returns along the agent's own actions (1-step TD smears the fines' tail)
    noise=0.05,             # the agent's exploration noise, small so that its n-step returns are near on-policy
    updates_per_step=2,     # two updates per environment step: the critic keeps up with the actor once it moves
)
# Critic first: the actor is frozen (``actor_delay``) for the first 6,000 updates (of the default 30,000), while the
# critic learns the initial, coasting policy (a ≡ 0). A run with no more updates than that (``--quick``) freezes it
# for a fifth of its own instead, so that any budget trains an actor.
ACTOR_DELAY, SHORT_RUN_DELAY = 6000, 0.2
# What a run's own settings give, not ``CarConfig.online``: the algorithm, the seed, the budget, the distortion
OWN = ("algo", "seed", "env_steps", "warmup", "distortion", "agent")


def agent_config(algo: str, seed: int = 0, distortion="cvar:0.1", settings: dict | None = None):
    """The agent's Config of the car's ``algo`` (``oraac.Config`` for RAAC and D4PG, ``wcpg.Config`` for WCPG): its
    agent's ``"car"`` preset, the variant, the seed, the ``distortion`` (RAAC's), ``settings`` (the agent's fields
    of ``CarConfig.online``) and what the car fixes (D4PG: the neutral distortion), in that order."""
    if algo not in ALGOS:
        raise TinyOraacError(f"unknown algorithm {algo!r}; choose one of {sorted(ALGOS)}")
    agent, variant, fixed = ALGOS[algo]
    own = {"distortion": distortion} if "distortion" in agent.Config.__dataclass_fields__ else {}
    return agent.Config.preset("car", variant, **{"seed": int(seed), **own, **(settings or {}), **fixed})


def agent_of(rc: online.OnlineConfig):
    """The agent (``agent.Agent``) whose Config the online run ``rc`` holds: the first argument of ``online.train``."""
    for agent, _, _ in ALGOS.values():
        if isinstance(rc.agent, agent.Config):
            return agent
    raise TinyOraacError(f"no algorithm of the car has an agent of {type(rc.agent).__name__}")


def split_settings(algo: str, settings: dict) -> tuple[dict, dict]:
    """``(loop, agent)``: the settings of ``CarConfig.online`` for the online loop (``OnlineConfig``'s fields) and
    for ``algo``'s agent (its Config's fields, by plain name or as ``agent.NAME``); the fields of another agent's
    Config (WCPG's ``alpha`` for RAAC) are left out. A TinyOraacError names a key that is none of these."""
    loop, agent = {}, {}
    for key, value in settings.items():
        where = _place(algo, key)
        if where == "loop":
            loop[key] = value
        elif where == "agent":
            agent[key.removeprefix("agent.")] = value
    return loop, agent


def _names(Config) -> set:
    """The fields of ``Config`` that ``CarConfig.online`` may set."""
    return {f.name for f in dataclasses.fields(Config)} - set(OWN)


def _place(algo: str, key: str) -> str | None:
    """Where the setting ``key`` of ``CarConfig.online`` goes in a run of ``algo``: "loop", "agent" or None (a
    field of another algorithm's agent); a TinyOraacError if it is a field of none."""
    name = key.removeprefix("agent.")
    if name == key and name in _names(online.OnlineConfig):
        return "loop"
    if name in _names(ALGOS[algo][0].Config):
        return "agent"
    anyone = set().union(*(_names(agent.Config) for agent, _, _ in ALGOS.values()))
    if name not in anyone:
        raise TinyOraacError(f"{key!r} is not a setting of the online loop or of the car's agents (the algorithm, "
                             f"seeds, steps, warm-up and distortion are the car's own): choose from "
                             f"{', '.join(sorted(_names(online.OnlineConfig) | anyone))}")
    return None


def drive_to_random_speed(rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """The exploratory prefix of a training episode: from rest, hold a throttle c ~ U[0.3, 1] until a speed
    u ~ U[0, 1.5], i.e. for k = ⌊u/(c Δt)⌋ steps; then the agent drives. Episodes thus hand over to the agent at
    every speed on both sides of the limit, reached by driving (the environment still starts at rest)."""
    c, u = rng.uniform(0.3, 1.0), rng.uniform(0.0, 1.5)
    return np.array([c], np.float32), int(u / (c * car_env.DT))


@dataclass
class CarConfig:
    """The car experiment: which runs, how long, how evaluated; ``online`` changes the loop's settings (``RECIPE``)
    and the agents' (their ``"car"`` presets)."""
    algos: tuple = setting(("raac", "d4pg", "wcpg"), "algorithms to run (names of ALGOS)")
    seeds: tuple = setting((0, 1, 2), "training seeds (the paper's 5: --seeds 0 1 2 3 4, ~7½ minutes)")
    distortion: object = setting("cvar:0.1", "RAAC's risk distortion (spec, file.py:fn or module:fn)")
    env_steps: int = setting(16000, "environment interactions per run, warm-up included", at_least=1)
    warmup: int = setting(1000, "warm-up steps: no updates yet (prefix, then the initial actor)", at_least=0)
    eval_episodes: int = setting(200, "evaluation episodes per final policy (paper: 1000 steps)", at_least=1)
    workers: int = setting(3, "parallel worker processes (one BLAS thread each), one per job", at_least=1)
    population: int = setting(0, "seeds trained together as one population (0: all of an algorithm)", at_least=0)
    out: str = setting("runs/car", "output folder for results.json and the figures")
    online: dict = setting(help="settings of the online loop (online.OnlineConfig) or of the agents (their Config, "
                                "by name or as agent.NAME) that differ from the recipe, e.g. {\"noise\": 0.3}",
                           factory=dict)
    checkpoint_every: int = setting(1000, "save each run every this many steps in OUT/checkpoints (0: never)",
                                    at_least=0)
    resume: bool = setting(False, "continue the runs saved in OUT/checkpoints (same settings)")
    trace_every: int = setting(0, "every this many steps record the policy (policy_trace.png; 0: never)",
                               at_least=0)

    # --quick: a pipeline check in seconds (1,272 updates, the actor moving after 254; warm-up: ``scaled_warmup``)
    QUICK = dict(seeds=(0,), env_steps=700, eval_episodes=20)

    def __post_init__(self):
        self.distortion = distortions.get(self.distortion)  # parsed and checked once, here (fails early)

    def run_config(self, algo: str, seed: int) -> online.OnlineConfig:
        """The OnlineConfig of one (algorithm, seed) run: the recipe and the agent's Config (``agent_config``), the
        actor frozen for its first ``ACTOR_DELAY`` updates (a fifth of a shorter run's; unless ``online`` sets
        ``actor_delay``), then ``online``'s settings."""
        loop, settings = split_settings(algo, self.online)
        rc = online.OnlineConfig(agent=agent_config(algo, seed, self.distortion, settings), env_steps=self.env_steps,
                                 warmup=self.warmup, warmup_low=0.0, warmup_high=1.0,
                                 **{**RECIPE, "eval_every": self.trace_every, **loop})
        if "actor_delay" not in loop:
            start = rc.warmup if rc.learning_starts is None else rc.learning_starts
            updates = max(0, rc.env_steps - start) * rc.updates_per_step
            rc.actor_delay = ACTOR_DELAY if updates > ACTOR_DELAY else round(SHORT_RUN_DELAY * updates)
        return rc

    def check(self) -> None:
        """Every setting in its domain, before any work: a TinyOraacError naming the first that is not."""
        bad = [a for a in self.algos if a not in ALGOS]
        if bad or not self.algos:
            raise TinyOraacError(f"unknown algorithm(s) {bad}; choose from {sorted(ALGOS)}")
        check_seeds(self.seeds)
        fields.check(self, "car setting ")
        if not self.warmup < self.env_steps:
            raise TinyOraacError(f"need 0 ≤ warmup < env_steps (--warmup below --steps), got warmup={self.warmup}, "
                                 f"env_steps={self.env_steps}")
        idle = [key for key in self.online if all(_place(algo, key) is None for algo in self.algos)]
        if idle:
            raise TinyOraacError(f"{', '.join(idle)}: not a setting of {' or '.join(NAMES[a] for a in self.algos)} "
                                 f"(a field of another algorithm's agent)")
        for algo in self.algos:             # OnlineConfig and the agents' Configs check theirs
            self.run_config(algo, self.seeds[0])


def batch_size(online_settings: dict | None = None) -> int:
    """B of the car's runs: the agents' "car" preset's, unless ``online_settings`` (``CarConfig.online``) set it."""
    given = online_settings or {}
    return given.get("batch_size", given.get("agent.batch_size", agent_config("raac").batch_size))


def quick_budget(batch: int | None = None, **given) -> dict:
    """``--quick``'s CarConfig settings: ``CarConfig.QUICK``'s budget, then the settings ``given``; the warm-up
    scaled to the steps (``scaled_warmup``, for batches of ``batch``, default the car's) unless given. What the
    command and notebook 04 use."""
    kw = {**CarConfig.QUICK, **given}
    kw.setdefault("warmup", scaled_warmup(kw["env_steps"], batch))
    return kw


def scaled_warmup(env_steps: int, batch: int | None = None) -> int:
    """The default's warm-up share of the steps (1,000 of 16,000) at a budget of ``env_steps`` (``--quick``), at
    least one batch of ``batch`` (default the car's; the buffer must hold one when updates start) and at most half
    the steps."""
    batch = batch_size() if batch is None else batch
    return min(max(batch, round(env_steps * CarConfig.warmup / CarConfig.env_steps)), env_steps // 2)


class Diverged(DivergenceError):
    """Runs of ``run`` diverged; the others finished: ``results`` is what ``run`` returns, without the diverged
    runs (``results["diverged"]`` names them)."""

    def __init__(self, results: dict):
        failed = results["diverged"]
        super().__init__(f"{len(failed)} of {len(failed) + len(results['runs'])} runs diverged (the others "
                         f"finished): " + "; ".join(f"{NAMES[f['algo']]} seed {f['seed']}: {f['error']}"
                                                    for f in failed))
        self.results = results


def trace(act) -> dict:
    """How a policy looks during training (``--trace-every``): a(x = 1, v) on ``TRACE_V`` and one greedy episode
    from rest (the dynamics are deterministic, so its steps and risky steps are the policy's; Table 2's counts)."""
    res = evaluate.evaluate(car_env.make, act, 1, seed=0)
    grid = np.stack([np.full_like(TRACE_V, TRACE_X), TRACE_V], -1).astype(np.float32)      # (n_v, 2)
    return {"policy": [round(float(a), 4) for a in np.asarray(act(grid)).reshape(-1)],
            "total_steps": int(res["lengths"][0]) + 1, "risky_steps": int(res["risky"][0]),
            "return": float(res["returns"][0]), "reached": bool(res["terminated"][0])}


def checkpoint_dir(cfg: CarConfig, algo: str, seed: int) -> Path:
    """Where the run (algo, seed) saves its checkpoint, and ``resume`` looks for it: OUT/checkpoints/ALGO-seedN."""
    return Path(cfg.out) / "checkpoints" / f"{algo}-seed{seed}"


def final_agent(cfg: CarConfig, algo: str, seed: int):
    """``(run config, agent, TrainState)`` of the final policy of run (algo, seed), restored from the checkpoint
    that ``run`` saved in ``checkpoint_dir`` (``checkpoint_every`` > 0): for looking at a trained agent again."""
    rc, folder = cfg.run_config(algo, seed), checkpoint_dir(cfg, algo, seed)
    if not checkpoint.exists(folder):
        raise TinyOraacError(f"no checkpoint of {NAMES.get(algo, algo)} seed {seed} in {folder}: train it first "
                             f"(car.run with checkpoint_every > 0 and out={cfg.out!r})")
    r = online.Run(agent_of(rc), rc, car_env.make, S_MEAN, S_STD, resume=True, checkpoint_dir=folder,
                   prefix=drive_to_random_speed)
    return rc, r.agent, r.state


def run_group(cfg: CarConfig, algo: str, seeds, progress: bool = False) -> list[dict]:
    """Train one algorithm on ``seeds`` (several: as one ``population``, the same numbers as one by one, faster),
    evaluate each final policy; one ``_evaluate_run`` result per seed, plain data (it crosses process boundaries).
    A seed that diverges gives ``{"algo", "seed", "error"}`` instead; the others train on."""
    rcs, agent = [cfg.run_config(algo, s) for s in seeds], ALGOS[algo][0]
    t0 = time.time()
    dirs = [checkpoint_dir(cfg, algo, s) if cfg.checkpoint_every else None for s in seeds]
    kw = dict(checkpoint_every=cfg.checkpoint_every, resume=cfg.resume, prefix=drive_to_random_speed,
              evaluate=trace if cfg.trace_every else None)
    if len(seeds) == 1:
        try:
            hists = [online.train(agent, rcs[0], car_env.make, S_MEAN, S_STD, progress=progress,
                                  checkpoint_dir=dirs[0], desc=f"{NAMES[algo]} seed {seeds[0]}", **kw)]
        except DivergenceError as e:
            hists = [e]
    else:
        hists = population.train(agent, rcs, car_env.make, S_MEAN, S_STD, progress=progress, checkpoint_dirs=dirs,
                                 descs=[f"{NAMES[algo]} seeds {', '.join(map(str, seeds))}"] * len(seeds), **kw)
    train_s = time.time() - t0
    return [{"algo": algo, "seed": int(seed), "error": str(hist)} if isinstance(hist, DivergenceError)
            else _evaluate_run(cfg, algo, seed, rc, hist, train_s) for seed, rc, hist in zip(seeds, rcs, hists)]


def _evaluate_run(cfg: CarConfig, algo: str, seed: int, rc, hist: dict, train_s: float) -> dict:
    """The evaluation of one trained run: Table 2's columns, returns, quantiles, trajectory and trace."""
    pi = online.act_fn(hist)
    res = evaluate.evaluate(car_env.make, pi, cfg.eval_episodes, seed=1_000_000 + 10_000 * int(seed),
                            record=True, gamma=rc.agent.gamma)
    s0 = np.zeros((1, 2), np.float32)
    z = online.quantile_fn(hist)(s0, pi(s0), TAU[None])[0]                          # (N,)
    L = int(res["lengths"][0])                  # the dynamics are deterministic: every episode drives the same path
    per_seed = {"seed": int(seed), **_metrics(res), "train_seconds": round(train_s, 1),
                "updates": hist["state"].step}
    return {"algo": algo, "seed": int(seed), "per_seed": per_seed, "returns": res["returns"],
            "discounted": res["discounted"], "quantiles": z, "obs": res["obs"][0, :L + 1],
            "actions": res["actions"][0, :L], "trace": hist["evals"]}


def _metrics(res: dict) -> dict:
    """The four columns of Table 2 from a rollouts result (means over evaluation episodes)."""
    s = evaluate.summary(res)
    return {"cvar_0.1": s["cvar_0.1"], "mean": s["mean"], "risky_steps": s["risky_steps"],
            "total_steps": s["duration"] + 1.0}


def jobs_of(cfg: CarConfig) -> list[tuple[str, tuple]]:
    """The worker jobs: (algorithm, seeds), each a population of up to ``cfg.population`` seeds (0: all)."""
    k = cfg.population or len(cfg.seeds)
    return [(a, tuple(cfg.seeds[i:i + k])) for a in cfg.algos for i in range(0, len(cfg.seeds), k)]


def run(cfg: CarConfig, progress: bool = True) -> dict:
    """All runs of ``cfg`` (in ``cfg.workers`` processes); returns {"config", "algorithms", "runs", "seconds"}.
    If runs diverge, the others train to the end and :class:`Diverged` carries their results."""
    cfg.check()
    jobs = jobs_of(cfg)
    t0, done = time.time(), []
    if cfg.workers <= 1 or len(jobs) == 1:
        for a, seeds in jobs:
            done.extend(run_group(cfg, a, seeds, progress=progress))
    else:
        n_runs = len(cfg.algos) * len(cfg.seeds)
        process.one_blas_thread()  # inherited by the spawned workers before they import NumPy
        with Progress(n_runs, f"car: {n_runs} runs in {len(jobs)} jobs on {cfg.workers} workers",
                      enabled=progress) as bar, \
                cf.ProcessPoolExecutor(cfg.workers, mp_context=mp.get_context("spawn"),
                                       initializer=process.keep_freed_memory) as pool:
            futures = [pool.submit(run_group, cfg, a, seeds) for a, seeds in jobs]
            for f in cf.as_completed(futures):
                rs = f.result()
                done.extend(rs)
                cvar = [r["per_seed"]["cvar_0.1"] for r in rs if "error" not in r]
                bar.update(len(rs), last=f"{NAMES[rs[0]['algo']]}/{','.join(str(r['seed']) for r in rs)}",
                           **({"cvar": float(np.mean(cvar))} if cvar else {}))
    done.sort(key=lambda r: (cfg.algos.index(r["algo"]), cfg.seeds.index(r["seed"])))
    failed, done = [r for r in done if "error" in r], [r for r in done if "error" not in r]
    algorithms = {}
    for a in cfg.algos:
        rows = [r["per_seed"] for r in done if r["algo"] == a]
        if rows:
            algorithms[NAMES[a]] = {"per_seed": rows, "summary": {m: mean_std([x[m] for x in rows]) for m in METRICS}}
    config = {**dataclasses.asdict(cfg), "distortion": distortions.label(cfg.distortion)}
    config["online_defaults"] = cfg.run_config(cfg.algos[0], cfg.seeds[0]).to_dict()
    results = {"config": config, "algorithms": algorithms, "runs": done, "seconds": time.time() - t0}
    if failed:
        raise Diverged({**results, "diverged": failed})
    return results


def paper_table() -> dict:
    """Table 2 of the paper: {algo: {metric: [mean, std]}}."""
    text = (Path(__file__).parent / "paper_tables.json").read_text()
    return json.loads(text)["table2_car_offpolicy"]


def format_table(algorithms: dict) -> str:
    """Our mean (std) over seeds beside the paper's, one row per algorithm."""
    paper = paper_table()
    cells = {name: [(f"{e['summary'][m]['mean']:.1f} ({e['summary'][m]['std']:.1f})",
                     (lambda p: f"{p[0]:g} ({p[1]:g})" if p else "-")(paper.get(name, {}).get(m)))
                    for m in METRICS] for name, e in algorithms.items()}
    w = max([len(o) for row in cells.values() for o, _ in row] + [8])          # width of "ours"
    head = f"{'':6s}" + "".join(f" | {t:^{w + 12}s}" for t in ("CVaR_0.1", "Mean", "Risky Steps", "Total Steps"))
    lines = [head, f"{'':6s}" + f" | {'ours':>{w}s} {'paper':>11s}" * 4, "-" * len(head)]
    for name, row in cells.items():
        lines.append(f"{name:6s}" + "".join(f" | {o:>{w}s} {p:>11s}" for o, p in row))
    return "\n".join(lines)


def save(results: dict, out: str | Path) -> list[Path]:
    """results.json and the three figures (four with traces) into ``out``; returns the paths written."""
    from .. import plots  # matplotlib only here
    out = Path(out)
    runs, names = results["runs"], list(results["algorithms"])
    by = {n: [r for r in runs if NAMES[r["algo"]] == n] for n in names}
    traces = {n: {str(r["seed"]): r["trace"] for r in by[n]} for n in names if any(r["trace"] for r in by[n])}
    doc = {k: results[k] for k in ("config", "algorithms", "seconds", "diverged") if k in results}
    if traces:   # {"x", "v" (the grid), "algorithms": {name: {seed: [{env_step, policy, total_steps, ...}]}}}
        doc["traces"] = {"x": TRACE_X, "v": TRACE_V.tolist(), "algorithms": traces}
    write_json(out / "results.json", doc)
    figs = {"car_trajs.png": plots.trajectories({n: {r["seed"]: (r["obs"], r["actions"]) for r in by[n]}
                                                 for n in names}),
            "returns.png": plots.return_histograms({n: [r["returns"] for r in by[n]] for n in names}),
            "quantiles.png": plots.quantile_functions(
                {n: {"tau": TAU, "learned": np.stack([r["quantiles"] for r in by[n]]),
                     "empirical": np.stack([r["discounted"] for r in by[n]]), "seeds": [r["seed"] for r in by[n]],
                     "gaussian": n == "WCPG"}
                 for n in names})}
    if traces:
        figs["policy_trace.png"] = plots.policy_trace(traces, TRACE_V, TRACE_X)
    paths = [out / "results.json"]
    for fname, fig in figs.items():
        fig.savefig(out / fname, dpi=110, bbox_inches="tight")
        plots.close(fig)
        paths.append(out / fname)
    return paths
