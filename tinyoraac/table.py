"""The sweep behind Table 1: datasets × algorithms × seeds, run in worker processes, printed beside the paper.

    python -m tinyoraac.table                                   # all six datasets, all rows, 5 seeds
    python -m tinyoraac.table --datasets hopper-medium --rows O-RAAC_0.1 O-D4PG --seeds 3 --steps 5000
    python -m tinyoraac.table --lambdas 0.05 0.1 0.25 0.5 1.0 --rows O-RAAC_0.1     # the λ ablation
    python -m tinyoraac.table --rows O-RAAC_0.1 O-D4PG --set batch_size=64        # an agent setting, own folders

The sweep is a list of independent jobs (one ``offline.OfflineConfig`` each) handed to a
``concurrent.futures`` executor: the local default is a process pool with one BLAS thread per worker;
``sweep(jobs, executor=...)`` takes any other executor (a cluster's) unchanged. A job whose
``OUT/<dataset>/<row>/seed<k>/results.json`` exists with the same settings is skipped, so an interrupted
sweep resumes where it stopped and a larger sweep reuses a smaller one. The table prints CVaR_0.1, Mean and
Duration as mean (std) over seeds per dataset block, each beside the paper's figure, and is written to
``OUT/table.md`` and ``OUT/table.json`` (``{"config", "datasets": {name: {"algorithms": {row: {"per_seed",
"summary"}}}}}``).
"""
from __future__ import annotations

from . import one_blas_thread

one_blas_thread()  # one BLAS thread per run, --workers 1 included (before NumPy is imported)

import argparse  # noqa: E402
import concurrent.futures as cf  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import os  # noqa: E402
from pathlib import Path  # noqa: E402

from . import offline  # noqa: E402
from .envs.mujoco import MAIN_DATASETS  # noqa: E402
from .metrics import mean_std  # noqa: E402
from .utils import TinyOraacError, atomic_write, parse_settings, write_json  # noqa: E402

PAPER = json.loads((Path(__file__).parent / "paper_tables.json").read_text())["table1_offline_mujoco"]
METRICS = ("cvar_0.1", "mean", "duration")
# Table 1's rows: name -> the OfflineConfig fields that make it. Later issues add rows with ``add_row``.
ROWS = {
    "O-RAAC_0.1": dict(algo="oraac", distortion="cvar:0.1"),
    "O-RAAC_0.25": dict(algo="oraac", distortion="cvar:0.25"),
    "O-RAAC_CPW": dict(algo="oraac", distortion="cpw:0.71"),
    "O-D4PG": dict(algo="o-d4pg"),
    "RAAC": dict(algo="raac", distortion="cvar:0.1"),
    "VAE": dict(algo="vae"),
    "Behavior": dict(algo="behavior"),
}


def add_row(name: str, **fields) -> None:
    """A new row of the table, e.g. ``add_row("O-WCPG", algo="o-wcpg")``."""
    ROWS[name] = fields


add_row("O-WCPG", algo="o-wcpg")   # issue 7: tinyoraac/owcpg.py
add_row("BEAR", algo="bear")       # issue 7: tinyoraac/bear.py


def distortion_rows(specs) -> list:
    """An O-RAAC row per distortion spec (a built-in, ``file.py:fn`` or ``module:fn``): their names."""
    names = []
    for spec in specs:
        name = offline.label(offline.OfflineConfig(algo="oraac", distortion=spec))   # checks the spec too
        add_row(name, algo="oraac", distortion=spec)
        names.append(name)
    return names


def _value(v) -> str:
    """A setting's value as a folder-name and row-name part: 64, 0.001, 32-32 (a list), cvar:0.1 (no "/")."""
    return "-".join(_value(x) for x in v) if isinstance(v, (list, tuple)) else f"{v:g}" if isinstance(v, float) \
        else str(v).replace("/", "_")


def job_dir(out: Path, cfg: offline.OfflineConfig, row: str) -> Path:
    """``OUT/<dataset>/<row>[/lam<λ>][/<key><value>...]/seed<k>``.

    A λ equal to the dataset's default is Table 1's own run; each ``--set`` agent setting adds a folder, so a
    sweep of a setting never touches the runs of another."""
    lam = "" if cfg.lam is None or cfg.lam == cfg.default_lam else f"/lam{cfg.lam:g}"
    sets = "".join(f"/{k}{_value(v)}" for k, v in sorted(cfg.agent.items()))
    return Path(out) / cfg.dataset / f"{row}{lam}{sets}" / f"seed{cfg.seed}"


def row_key(row: str, cfg: offline.OfflineConfig) -> str:
    """The table row of a job: ``ROW``, ``ROW λ=x`` for a λ run, plus `` key=value`` per agent setting."""
    return row + ("" if cfg.lam is None else f" λ={cfg.lam:g}") + "".join(
        f" {k}={_value(v)}" for k, v in sorted(cfg.agent.items()))


def is_done(folder: Path, cfg: offline.OfflineConfig) -> bool:
    """A finished run with exactly these settings (a different budget or λ is not the same run)."""
    try:
        return json.loads((folder / "results.json").read_text())["config"] == json.loads(json.dumps(cfg.resolved()))
    except (OSError, ValueError, KeyError):
        return False


def _die_with_parent(parent: int) -> None:
    """Worker initializer: exit when the sweep's process is gone (killed or closed), instead of running on."""
    import threading
    import time

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def _run_job(args) -> str:
    cfg, folder = args
    offline.run(cfg, folder)
    return str(folder)


def make_jobs(datasets, rows, seeds, out, lambdas=(None,), **overrides) -> list:
    jobs = []
    for name in datasets:
        for row in rows:
            if row not in ROWS:
                raise TinyOraacError(f"unknown row {row!r}; choose from {list(ROWS)}")
            for lam in lambdas if ROWS[row]["algo"] not in ("behavior", "vae", "bear") else (None,):  # no λ there
                for seed in range(seeds):
                    cfg = offline.OfflineConfig(dataset=name, seed=seed, lam=lam, **{**ROWS[row], **overrides})
                    jobs.append((row, cfg, job_dir(out, cfg, row)))
    return jobs


def sweep(jobs: list, workers: int = 2, executor: cf.Executor | None = None, log=print) -> list:
    """Run the jobs not yet done; returns the folders of all jobs. Workers use one BLAS thread each."""
    todo = [(cfg, folder) for _, cfg, folder in jobs if not is_done(folder, cfg)]
    log(f"{len(jobs)} runs: {len(jobs) - len(todo)} already done, {len(todo)} to run on {workers} worker(s)")
    if todo and executor is None and workers <= 1:
        for i, job in enumerate(todo):
            log(f"[{i + 1}/{len(todo)}] {_run_job(job)}")
    elif todo:
        one_blas_thread(force=True)  # inherited by the spawned workers before they import NumPy
        own = executor is None
        ex = executor or cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                                initializer=_die_with_parent, initargs=(os.getpid(),))
        try:
            futures = [ex.submit(_run_job, job) for job in todo]
            for i, f in enumerate(cf.as_completed(futures)):
                log(f"[{i + 1}/{len(todo)}] {f.result()}")
        finally:
            if own:
                ex.shutdown(cancel_futures=True)
    return [folder for _, _, folder in jobs]


def finished(jobs: list):
    """``(row key, cfg, results.json)`` of each finished job, keyed by ``row_key``."""
    for row, cfg, folder in jobs:
        try:
            res = json.loads((folder / "results.json").read_text())
        except OSError:
            continue
        yield row_key(row, cfg), cfg, res


def load_runs(jobs: list) -> dict:
    """``{dataset: {row: [results.json of each finished seed]}}``."""
    runs: dict = {}
    for key, cfg, res in finished(jobs):
        runs.setdefault(cfg.dataset, {}).setdefault(key, []).append(res)
    return runs


def write_figures(jobs: list, out: Path) -> list:
    """learning_curves.png, risk_histograms.png (medium_hist) and, for a λ sweep, lambda_ablation.png."""
    from . import plots_offline  # matplotlib only when figures are asked for
    runs = load_runs(jobs)
    paths = [out / "learning_curves.png"]
    plots_offline.learning_curves(runs, paths[0])
    if any(r in rows for rows in runs.values() for r in ("O-RAAC_0.1", "O-D4PG")):
        paths.append(out / "risk_histograms.png")
        plots_offline.risk_histograms(runs, path=paths[-1])
    points: dict = {}
    for _, cfg, res in finished(jobs):
        if cfg.lam is not None:
            points.setdefault(cfg.dataset, {}).setdefault(cfg.lam, []).append(res["selected"]["cvar_0.1"])
    if points:
        paths.append(out / "lambda_ablation.png")
        plots_offline.lambda_ablation(points, paths[-1])
    return paths


def collect(jobs: list) -> dict:
    """``{dataset: {row: {"per_seed": [...], "summary": {metric: {"mean", "std"}}}}}`` of the finished jobs."""
    table: dict = {}
    for key, cfg, res in finished(jobs):
        cell = table.setdefault(cfg.dataset, {}).setdefault(key, {"per_seed": []})
        cell["per_seed"].append({"seed": cfg.seed, **{k: v for k, v in res["selected"].items() if k != "estimate"},
                                 "final": res["final"]})
    for rows in table.values():
        for cell in rows.values():
            cell["summary"] = {m: mean_std([s[m] for s in cell["per_seed"]]) for m in METRICS}
            cell["summary_final"] = {m: mean_std([s["final"][m] for s in cell["per_seed"]]) for m in METRICS}
    return table


def markdown(table: dict) -> str:
    """Table 1's layout: a block per dataset, cells "ours (paper)" as mean (std) over seeds."""
    lines = []
    for name, rows in table.items():
        env, level = name.split("-")[:2]
        paper = PAPER.get(env, {}).get(level, {})
        lines += [f"\n**{name}** (selected checkpoint, fresh evaluation episodes; n = seeds)\n",
                  "| algorithm | n | CVaR_0.1 | paper | Mean | paper | Duration | paper | final CVaR_0.1 | final Mean |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for row, cell in rows.items():
            s, f, p = cell["summary"], cell["summary_final"], paper.get(row.split(" ")[0], {})
            fmt = lambda m: f"{m['mean']:.0f} ({m['std']:.0f})"
            pp = lambda k: f"{p[k][0]:g} ({p[k][1]:g})" if k in p else "–"
            lines.append(f"| {row} | {len(cell['per_seed'])} | {fmt(s['cvar_0.1'])} | {pp('cvar_0.1')} | "
                         f"{fmt(s['mean'])} | {pp('mean')} | {fmt(s['duration'])} | {pp('duration')} | "
                         f"{fmt(f['cvar_0.1'])} | {fmt(f['mean'])} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m tinyoraac.table", description=__doc__.splitlines()[0])
    p.add_argument("--datasets", nargs="*", default=list(MAIN_DATASETS),
                   help="dataset names (default: Table 1's six; the paper's penalties: NAME-paper)")
    p.add_argument("--rows", nargs="*", default=list(ROWS), help=f"rows (default: all of {list(ROWS)})")
    p.add_argument("--distortion", nargs="*", default=[], metavar="SPEC",
                   help="add an O-RAAC row per distortion (cvar:0.3, my_risk.py:fn, module:fn)")
    p.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per (dataset, row)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (one BLAS thread each)")
    p.add_argument("--steps", type=int, default=None, help="gradient steps per run (default: the preset's)")
    p.add_argument("--preset", default="cpu", help=f"one of {sorted(offline.BUDGETS)}")
    p.add_argument("--lambdas", type=float, nargs="*", default=None, help="λ values: the ablation sweep")
    p.add_argument("--eval-every", type=int, default=None, help="steps between evaluations (default steps/20)")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--final-episodes", type=int, default=100)
    p.add_argument("--data-size", type=int, default=offline.data.DEFAULT_SIZE)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="agent",
                   help="an agent setting for every run, e.g. --set batch_size=64 --set actor_hidden=[32,32] "
                        "(repeatable; the runs go to their own folders)")
    p.add_argument("--out", default="runs/table", help="output folder")
    p.add_argument("--no-figures", action="store_true", help="write the table only")
    p.add_argument("--report-only", action="store_true", help="run nothing: the table of the runs finished so far")
    a = p.parse_args(argv)
    try:
        rows = list(dict.fromkeys(a.rows + distortion_rows(a.distortion)))
        agent = parse_settings(a.agent, "a field of tinyoraac.oraac.Config (or of the row's algorithm)")
        jobs = make_jobs(a.datasets, rows, a.seeds, Path(a.out), lambdas=a.lambdas or (None,), steps=a.steps,
                         preset=a.preset, eval_every=a.eval_every, eval_episodes=a.eval_episodes, final_episodes=a.final_episodes,
                         data_size=a.data_size, agent=agent)
        if not a.report_only:
            for name in a.datasets:  # make missing datasets once, here, rather than in every worker at once
                offline.data.load(name, size=a.data_size)
            sweep(jobs, a.workers)
    except TinyOraacError as e:
        raise SystemExit(f"error: {e}")
    table = collect(jobs)
    text = markdown(table)
    print(text)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "table.md", lambda tmp: Path(tmp).write_text(text))
    write_json(out / "table.json", {"config": vars(a), "datasets": {k: {"algorithms": v} for k, v in table.items()}})
    figures = write_figures(jobs, out) if not a.no_figures else []
    print(f"wrote {out}/table.md, {out}/table.json" + "".join(f", {p.name}" for p in figures))


if __name__ == "__main__":
    main()
