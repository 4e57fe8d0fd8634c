"""Fingerprints of every number the learning code makes: a refactor must leave all of them unchanged, bit for bit.

    python benchmarks/fingerprints.py --save /tmp/before.json     # on the code before a change
    python benchmarks/fingerprints.py --check /tmp/before.json    # after it: exit 1 and name what differs

Each entry is the sha256 of the exact bytes of a run's results: every parameter, target and Adam moment leaf
(``checkpoint.agent_tree``) with its path, the step counts, every logged metric (as ``float.hex``), histories
and rollouts. Covered (small sizes, about 3 minutes on one core):

* ``oraac.update`` for each algorithm of the family (oraac with cvar / cpw / wang / power, o-d4pg, raac, vae),
  with ``actor_every`` = 2, n-step discounts ``g``, the paper's 16-wide critic merge and (where the code has it)
  BCQ's best of ``n_action_samples`` = 3;
* ``oraac.train`` (the offline loop) with evaluations, best-by-CVaR selection, and a run killed at an
  evaluation and resumed from its checkpoint (which must equal the uninterrupted one);
* WCPG, O-WCPG and BEAR updates, and their ``train`` through the same loop;
* the car's online loop (``online.train``) for RAAC, D4PG and WCPG: 300 environment steps of updates;
* ``population.train`` of 3 seeds for RAAC and WCPG, each seed checked against its solo run;
* ``car.run`` end to end (two algorithms, two seeds, a population and the evaluation of Table 2's columns);
* ``offline.run`` of O-RAAC, O-WCPG and BEAR on a synthetic Hopper-shaped dataset (evaluation in MuJoCo),
  and O-WCPG's ``return_distribution``;
* every built-in distortion on a grid, the normal helpers, WCPG's CVaR factor and the exact car analysis;
* ``evaluate`` rollouts of fixed policies on the car and on Hopper.

Numbers depend on the machine's BLAS kernels: compare before and after on the same machine (one BLAS thread).
The module paths it imports are tried new first, then old, so the same file runs on the code before and after.
"""
from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
os.environ.setdefault("TINYORAAC_QUIET", "1")

import argparse  # noqa: E402
import hashlib  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def _module(*names):
    """The first of ``names`` that imports (new layout first, then the old one)."""
    for name in names:
        try:
            return importlib.import_module(name)
        except ImportError:
            continue
    raise ImportError(f"none of {names}")


PATHS = {  # name: (new path, old path)
    "nn": ("tinyoraac.nn",), "oraac": ("tinyoraac.oraac",), "distortions": ("tinyoraac.distortions",),
    "car_env": ("tinyoraac.envs.car",), "wcpg": ("tinyoraac.baselines.wcpg", "tinyoraac.wcpg"),
    "bear": ("tinyoraac.baselines.bear", "tinyoraac.bear"),
    "checkpoint": ("tinyoraac.training.checkpoint", "tinyoraac.checkpoint"),
    "loop": ("tinyoraac.training.loop", "tinyoraac.loop"), "online": ("tinyoraac.training.online", "tinyoraac.online"),
    "population": ("tinyoraac.training.population", "tinyoraac.population"),
    "evaluation": ("tinyoraac.training.evaluate", "tinyoraac.evaluate"),
    "normal": ("tinyoraac.lib.normal", "tinyoraac.distortions"),
    "car": ("tinyoraac.experiments.car", "tinyoraac.car"),
    "car_exact": ("tinyoraac.experiments.car_exact", "tinyoraac.car_exact"),
    "offline": ("tinyoraac.experiments.offline", "tinyoraac.offline"),
    "owcpg_study": ("tinyoraac.experiments.owcpg", "tinyoraac.owcpg"),
}
(nn, oraac, distortions, car_env, wcpg, bear, checkpoint, loop, online, population, evaluation, normal, car, car_exact,
 offline, owcpg_study) = (_module(*paths) for paths in PATHS.values())

F = np.float32
S, A, T = 3, 2, 500


def variant(Config, algo: str, **kw):
    """``Config`` in the variant ``algo`` at the class's plain defaults (``Config.ALGOS``), on old code and new."""
    return Config(**{**Config.ALGOS.get(algo, {}), **kw})


def offline_config(algo: str, steps: int, eval_every: int, agent: dict, **kw):
    """An ``offline.OfflineConfig`` on old code (steps, eval_every, agent as fields) and new (agent settings)."""
    if "settings" in offline.OfflineConfig.__dataclass_fields__:
        return offline.OfflineConfig(algo=algo, settings={"steps": steps, "eval_every": eval_every, **agent}, **kw)
    return offline.OfflineConfig(algo=algo, steps=steps, eval_every=eval_every, agent=agent, **kw)


# ---------------------------------------------------------------------------------------------------------------
# Hashing
# ---------------------------------------------------------------------------------------------------------------
def _feed(h, x) -> None:
    """Feed any result (pytrees, numbers, strings, histories) into the hash, types normalised."""
    if isinstance(x, dict):
        for k in sorted(x, key=str):
            h.update(f"<{k}>".encode())
            _feed(h, x[k])
    elif isinstance(x, (list, tuple)):
        h.update(b"[")
        for y in x:
            _feed(h, y)
        h.update(b"]")
    elif isinstance(x, (bool, np.bool_)) or x is None or isinstance(x, str):
        h.update(repr(x if not isinstance(x, np.bool_) else bool(x)).encode())
    elif isinstance(x, (int, np.integer)):
        h.update(f"i{int(x)}".encode())
    elif isinstance(x, (float, np.floating)):
        h.update(float(x).hex().encode())
    elif isinstance(x, np.ndarray):
        h.update(f"{x.dtype}{x.shape}".encode())
        h.update(np.ascontiguousarray(x).tobytes())
    else:
        raise TypeError(f"cannot fingerprint {type(x).__name__}")


def sha(x) -> str:
    h = hashlib.sha256()
    _feed(h, x)
    return h.hexdigest()


def agent(state) -> dict:
    """Everything an update changes: parameters, targets, Adam moments and counts, the step."""
    tree = checkpoint.agent_tree(state)
    return {"tree": {path: x for path, x in nn.tree_leaves(tree)}, "step": state.step}


# ---------------------------------------------------------------------------------------------------------------
# The cases
# ---------------------------------------------------------------------------------------------------------------
def dataset(seed=0, S=S, A=A, T=T):
    rng = np.random.default_rng(seed)
    return {"observations": rng.normal(size=(T, S)).astype(F), "actions": rng.uniform(-1, 1, (T, A)).astype(F),
            "rewards": rng.normal(size=T).astype(F), "next_observations": rng.normal(size=(T, S)).astype(F),
            "terminals": rng.random(T) < 0.05}


def updates(module, cfg, n=25, nstep=False, seed=0):
    """``n`` updates of an agent on batches of ``dataset()``; its state and every metric."""
    ds = dataset()
    rng = np.random.default_rng(seed)
    state = module.init(cfg, S, A, -1.0, 1.0, rng)
    metrics = []
    for _ in range(n):
        i = rng.integers(0, T, cfg.batch_size)
        batch = {"s": ds["observations"][i], "a": ds["actions"][i], "r": ds["rewards"][i],
                 "s2": ds["next_observations"][i], "d": ds["terminals"][i].astype(F)}
        if nstep:
            batch["g"] = (0.9 ** rng.integers(1, 4, cfg.batch_size) * (1.0 - batch["d"])).astype(F)
        _, m = module.update(state, batch, rng)
        metrics.append(m)
    return {"agent": agent(state), "metrics": metrics,
            "act": module.act(state, ds["observations"][:7]),
            "act_sampled": module.act(state, ds["observations"][:7], np.random.default_rng(1))}


TINY = dict(critic_width=16, actor_hidden=(16, 16), vae_hidden=(16, 16), batch_size=32)


def case_oraac_updates(out):
    for algo, extra in (("oraac", {}), ("oraac", dict(distortion="cpw:0.71")), ("oraac", dict(distortion="wang:-0.75")),
                        ("oraac", dict(distortion="power:-2", actor_every=2)), ("o-d4pg", {}), ("raac", {}),
                        ("vae", {}), ("oraac", dict(critic_merge=16, n_quantiles=8, n_target_quantiles=16))):
        cfg = variant(oraac.Config, algo, **TINY, **extra)
        key = f"oraac.update {algo} {sorted(extra.items())}"
        out[key] = sha(updates(oraac, cfg))
    if "n_action_samples" in oraac.Config.__dataclass_fields__:   # BCQ's best of n (in the target and in act)
        cfg = variant(oraac.Config, "oraac", **TINY, n_action_samples=3)
        out["oraac.update oraac n_action_samples 3"] = sha(updates(oraac, cfg))
    cfg = variant(oraac.Config, "raac", **TINY)
    out["oraac.update raac n-step g"] = sha(updates(oraac, cfg, nstep=True))
    st = oraac.init(cfg, S, A, -1.0, 1.0, np.random.default_rng(3))
    tau = np.random.default_rng(4).uniform(size=(5, 9)).astype(F)
    out["oraac.quantiles"] = sha(oraac.quantiles(st, dataset()["observations"][:5], np.zeros((5, A), F), tau))


def case_oraac_train(out):
    ds = dataset()
    probe = np.random.default_rng(9).normal(size=(16, S)).astype(F)

    def evaluate(act):       # a deterministic score of the policy, so that the selection is exercised
        a = act(probe)
        return {"cvar_0.1": float(-np.abs(a - 0.3).sum()), "mean": float(a.mean())}
    cfg = oraac.Config(steps=40, eval_every=10, log_every=5, **TINY)
    full = loop.train(oraac.AGENT, cfg, ds, evaluate=evaluate, progress=False)
    keep = lambda h: {"agent": agent(h["state"]), "log": h["log"], "evals": h["evals"], "best_step": h["best"]["step"],
                      "best": {p: x for p, x in nn.tree_leaves(h["best"]["params"])}}
    out["oraac.train"] = sha(keep(full))
    with tempfile.TemporaryDirectory() as d:
        calls = []

        def crash(act):
            calls.append(1)
            if len(calls) == 3:
                raise RuntimeError("killed")
            return evaluate(act)
        try:
            loop.train(oraac.AGENT, cfg, ds, evaluate=crash, progress=False, checkpoint_dir=d, checkpoint_every=10)
        except RuntimeError:
            pass
        resumed = loop.train(oraac.AGENT, cfg, ds, evaluate=evaluate, progress=False, checkpoint_dir=d,
                             checkpoint_every=10, resume=True)
    out["oraac.train resumed == uninterrupted"] = str(sha(keep(resumed)) == out["oraac.train"])
    out["oraac.train resumed"] = sha(keep(resumed))


def case_baselines(out):
    w = variant(wcpg.Config, "wcpg", **TINY)
    ow = variant(wcpg.Config, "o-wcpg", **TINY, actor_every=2)
    out["wcpg.update wcpg"] = sha(updates(wcpg, w))
    out["wcpg.update wcpg n-step g"] = sha(updates(wcpg, w, nstep=True))
    out["wcpg.update o-wcpg"] = sha(updates(wcpg, ow))
    st = wcpg.init(w, S, A, -1.0, 1.0, np.random.default_rng(3))
    tau = np.random.default_rng(4).uniform(size=(5, 9)).astype(F)
    s5, a5 = dataset()["observations"][:5], np.zeros((5, A), F)
    out["wcpg.quantiles, gaussian"] = sha([wcpg.quantiles(st, s5, a5, tau), *wcpg.gaussian(st, s5, a5)])
    b = bear.Config(critic_hidden=(16,), actor_hidden=(16,), vae_hidden=(16,), batch_size=32, warmstart_steps=10)
    out["bear.update"] = sha(updates(bear, b))
    bs = bear.Config(critic_hidden=(16,), actor_hidden=(16,), vae_hidden=(16,), batch_size=32, warmstart_steps=0,
                     eval_samples=4, kernel="gaussian", q_reduce="mean")
    out["bear.update eval_samples gaussian mean"] = sha(updates(bear, bs))
    ds = dataset()
    scores = lambda act: {"cvar_0.1": float(act(ds["observations"][:8]).sum()), "mean": 0.0}
    for name, module, cfg in (("owcpg.train", wcpg, variant(wcpg.Config, "o-wcpg", **TINY, steps=20, eval_every=5,
                                                             log_every=5)),
                              ("bear.train", bear, bs.__class__(**{**bs.to_dict(), "steps": 20, "eval_every": 5,
                                                                   "log_every": 5}))):
        h = loop.train(module.AGENT, cfg, ds, evaluate=scores, progress=False)
        out[name] = sha({"agent": agent(h["state"]), "log": h["log"], "evals": h["evals"], "best": h["best"]["step"]})


def _car_configs(algo, seeds):
    cfg = car.CarConfig(env_steps=1300, warmup=1000, online={"actor_delay": 200, "log_every": 50})
    return [cfg.run_config(algo, s) for s in seeds]


def _run(h) -> dict:
    return {"agent": agent(h["state"]), "log": h["log"], "episodes": h["episodes"], "evals": h["evals"]}


def _agents(cfgs) -> tuple:
    """The leading arguments of ``online.train`` / ``population.train`` for the car's run configs ``cfgs``: the
    agent (code whose run configs hold the agent's Config, ``OnlineConfig.agent``), or the agent and its configs
    from the experiment's table (``car.agent_of``, ``car.agent_config``), or none on code whose loop held it."""
    if not hasattr(car, "agent_of"):
        return ()
    if "agent" in online.OnlineConfig.__dataclass_fields__:
        return (car.agent_of(cfgs[0]),)
    agent, _ = car.agent_of(cfgs[0])
    return agent, [car.agent_config(c) for c in cfgs]


def _seed(c) -> int:
    return c.agent.seed if "agent" in online.OnlineConfig.__dataclass_fields__ else c.seed


def case_online(out):
    solo = {}
    for algo in ("raac", "d4pg", "wcpg"):
        for c in _car_configs(algo, (0, 1, 2) if algo != "d4pg" else (0,)):
            lead = _agents([c])
            lead = (lead[0], lead[1][0]) if len(lead) == 2 else lead
            h = online.train(*lead, c, car_env.make, car.S_MEAN, car.S_STD, progress=False,
                             prefix=car.drive_to_random_speed)
            solo[algo, _seed(c)] = sha(_run(h))
            out[f"online.train {algo} seed {_seed(c)}"] = solo[algo, _seed(c)]
    for algo in ("raac", "wcpg"):
        cfgs = _car_configs(algo, (0, 1, 2))
        hs = population.train(*_agents(cfgs), cfgs, car_env.make, car.S_MEAN, car.S_STD, progress=False,
                              prefix=car.drive_to_random_speed)
        same = [sha(_run(h)) == solo[algo, _seed(c)] for c, h in zip(cfgs, hs)]
        out[f"population.train {algo} 3 seeds == solo"] = str(all(same))
        out[f"population.train {algo} 3 seeds"] = sha([_run(h) for h in hs])


def case_car_run(out):
    with tempfile.TemporaryDirectory() as d:
        res = car.run(car.CarConfig(algos=("raac", "wcpg"), seeds=(0, 1), env_steps=500, warmup=250, eval_episodes=10,
                                    workers=1, checkpoint_every=0, out=d, trace_every=125,
                                    online={"actor_delay": 50}), progress=False)
    rows = {a: [{k: v for k, v in r.items() if k != "train_seconds"} for r in e["per_seed"]]
            for a, e in res["algorithms"].items()}
    runs = [{**r, "per_seed": rows[car.NAMES[r["algo"]]][i % 2]} for i, r in enumerate(res["runs"])]
    out["car.run"] = sha({"rows": rows, "runs": runs})


def hopper_dataset(T=400, seed=0):
    rng = np.random.default_rng(seed)
    S_, A_ = 11, 3
    ds = dataset(seed, S_, A_, T)
    ds["observations"] *= F(0.1)
    ds["next_observations"] *= F(0.1)
    ds["metadata"] = {"name": "hopper-medium", "env_id": "Hopper-v5", "size": T, "horizon": 500,
                      "risk": {"index": 1, "threshold": 0.1, "two_sided": True, "name": "pitch"}}
    ds["risky"] = rng.random(T) < 0.3
    return ds


def case_offline(out):
    ds = hopper_dataset()
    small = {"critic_width": 16, "actor_hidden": [16], "vae_hidden": [16], "batch_size": 32}
    states = {}
    for algo in ("oraac", "o-wcpg", "bear"):
        agent_kw = dict(small) if algo != "bear" else {"critic_hidden": [16], "actor_hidden": [16],
                                                        "vae_hidden": [16], "batch_size": 32, "warmstart_steps": 5}
        cfg = offline_config(algo, 20, 10, agent_kw, dataset="hopper-medium", eval_episodes=2, final_episodes=3)
        with tempfile.TemporaryDirectory() as d:
            res = offline.run(cfg, d, dataset=ds, checkpoint_every=10)
            saved = nn.load(Path(d) / "selected.npz")
            states[algo] = saved
        for key in ("runtime_s", "config"):   # the clock, and the settings as recorded (their layout changes)
            res.pop(key)
        out[f"offline.run {algo}"] = sha({"res": res, "selected": {p: x for p, x in nn.tree_leaves(saved)}})
    cfg = variant(wcpg.Config, "o-wcpg", critic_width=16, actor_hidden=(16,), vae_hidden=(16,), batch_size=32)
    st = wcpg.init(cfg, 11, 3, -1.0, 1.0, np.random.default_rng(0), states["o-wcpg"]["s_mean"],
                   states["o-wcpg"]["s_std"])
    st.params = states["o-wcpg"]["params"]
    dist = owcpg_study.return_distribution(st, "hopper-medium", episodes=3)
    out["owcpg.return_distribution"] = sha(dist)


def case_math(out):
    u = np.linspace(0, 1, 257, dtype=F)
    block = np.random.default_rng(0).uniform(size=(4, 6)).astype(F)
    specs = ["neutral", "cvar:0.1", "cvar:0.25", "cvar:1", "cpw:0.71", "cpw:1", "wang:-0.75", "wang:0.5", "power:-2",
             "power:1.5", "cvar:alpha=0.3"]
    out["distortions"] = sha({s: [distortions.get(s)(u), distortions.get(s)(block)] for s in specs})
    tau_rng = np.random.default_rng(5)
    out["distortions.sample_tau"] = sha(distortions.sample_tau(distortions.get("cpw:0.71"), tau_rng, (6, 8)))
    x = np.linspace(-8, 8, 401)
    p = np.linspace(1e-9, 1 - 1e-9, 401)
    out["normal"] = sha([normal.normal_cdf(x), normal.normal_pdf(x), normal.normal_ppf(p)])
    out["wcpg.cvar_factor"] = sha([wcpg.cvar_factor(a) for a in (0.01, 0.05, 0.1, 0.25, 0.5, 1.0)])
    ce = car_exact
    out["car_exact"] = sha([ce.stats(ce.full_throttle), ce.stats(ce.saturate), ce.stats(ce.constant(0.5), gamma=0.9),
                            ce.stats(ce.hold(0.8), x=0.3, v=0.5, first=0.2, t0=3)])


def case_evaluate(out):
    def pi(s):            # a fixed policy: throttle from (x, v), then brake
        return np.clip(1.0 - 0.8 * s[:, 1:2] + 0.1 * np.sin(7 * s[:, :1]), -1, 1)
    res = evaluation.evaluate(car_env.make, pi, 12, seed=3, record=True, gamma=0.99)
    out["evaluate car"] = sha([res, evaluation.summary(res)])
    from tinyoraac.envs.mujoco import make_env
    W = np.random.default_rng(0).normal(size=(11, 3)) * 0.3
    res = evaluation.evaluate(lambda: make_env("hopper-medium"), lambda s: np.tanh(s @ W), 4, seed=7, record=True,
                              gamma=0.9, max_steps=60)
    out["evaluate hopper"] = sha([res, evaluation.summary(res)])


CASES = [case_math, case_evaluate, case_oraac_updates, case_oraac_train, case_baselines, case_online, case_car_run,
         case_offline]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--save", help="write the fingerprints to this JSON file")
    p.add_argument("--check", help="compare with the fingerprints in this JSON file; exit 1 if any differs")
    p.add_argument("--only", nargs="*", help="run only these cases (names without 'case_')")
    a = p.parse_args(argv)
    out: dict = {}
    for case in CASES:
        if a.only and case.__name__[5:] not in a.only:
            continue
        t0 = time.time()
        case(out)
        print(f"{case.__name__:20s} {time.time() - t0:6.1f} s", file=sys.stderr, flush=True)
    if a.save:
        Path(a.save).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
        print(f"wrote {len(out)} fingerprints to {a.save}")
    if a.check:
        ref = json.loads(Path(a.check).read_text())
        bad = [k for k in out if ref.get(k) != out[k]]
        missing = [k for k in ref if k not in out and (not a.only or any(k.startswith(o) for o in a.only))]
        for k in bad:
            print(f"DIFFERS: {k}")
        print(f"{len(out) - len(bad)} of {len(out)} fingerprints identical" + (f"; not run: {len(missing)}" if missing else ""))
        return 1 if bad else 0
    for k, v in out.items():
        print(f"{v[:16]}  {k}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
