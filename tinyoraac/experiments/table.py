"""The sweep behind Table 1: datasets × algorithms × seeds, run in worker processes, printed beside the paper.

The command is ``python -m tinyoraac.table`` (``tinyoraac/table.py``), whose options are ``SweepConfig``'s fields.
The sweep is a list of independent jobs (one ``offline.OfflineConfig`` each) handed to a ``concurrent.futures``
executor: the local default is a process pool with one BLAS thread per worker; ``sweep(jobs, executor=...)`` takes
any other executor unchanged (a Dask cluster's: ``experiments/cluster.py``, docs/cluster.md). By default the seeds
of a (dataset, row) go to the executor as one job, trained as one population (``offline.run_population``: the same
numbers and per-seed files as alone); ``population=False`` runs each seed alone. A job whose run in
``OUT/<dataset>/<row>/seed<k>`` finished with today's settings (``is_done``) is skipped, so an interrupted sweep
resumes where it stopped and a larger one reuses a smaller one; runs made with other settings are made again (a
report, ``current``, leaves them out). The table: CVaR_0.1, Mean, Duration beside the paper's (``OUT/table.md``).
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from .. import data
from ..envs.mujoco import MAIN_DATASETS  # noqa: F401  (Table 1's datasets: budget.py and the command read them here)
from ..lib import fields, process
from ..lib.fields import setting
from ..metrics import mean_std
from ..training import checkpoint
from ..utils import TinyOraacError, check_seeds
from . import critic_first, offline
from .algorithms import ALGORITHMS, default_lam

PAPER = json.loads((Path(__file__).parent / "paper_tables.json").read_text())["table1_offline_mujoco"]
METRICS = ("cvar_0.1", "mean", "duration")
# Table 1's rows: name -> the OfflineConfig fields that make it (``add_row`` adds one).
ROWS = {
    "O-RAAC_0.1": dict(algo="oraac", settings={"distortion": "cvar:0.1"}),
    "O-RAAC_0.25": dict(algo="oraac", settings={"distortion": "cvar:0.25"}),
    "O-RAAC_CPW": dict(algo="oraac", settings={"distortion": "cpw:0.71"}),
    "O-D4PG": dict(algo="o-d4pg"),
    "RAAC": dict(algo="raac", settings={"distortion": "cvar:0.1"}),
    "VAE": dict(algo="vae"),
    "Behavior": dict(algo="behavior"),
    "O-WCPG": dict(algo="o-wcpg"),   # baselines/wcpg.py with the VAE and the perturbation actor
    "BEAR": dict(algo="bear"),       # baselines/bear.py
}
# Settings that make a run longer or shorter, not another variant: they name no folder and no row
BUDGET_SETTINGS = ("steps", "eval_every")


def add_row(name: str, algo: str, **settings) -> None:
    """A new row of the table, e.g. ``add_row("O-RAAC_0.5", "oraac", distortion="cvar:0.5")``: an algorithm
    and the agent settings that make the row."""
    ROWS[name] = dict(algo=algo, settings=settings)



@dataclass
class SweepConfig:
    """The sweep of ``python -m tinyoraac.table`` (its options are these fields; ``run`` runs it): a grid of
    datasets × rows × λ × seeds over the template run ``run``, each job ``dataclasses.replace(run, ...)``."""
    datasets: tuple = setting(tuple(MAIN_DATASETS), "dataset names: Table 1's six, or NAME-paper for the paper's "
                                                    "penalties")
    rows: tuple = setting(tuple(ROWS), "rows of the table (names of ROWS)")
    seeds: tuple[int, ...] = setting((0, 1, 2, 3, 4), "training seeds of every (dataset, row)", at_least=0)
    distortions: tuple = setting((), "an extra O-RAAC row per distortion spec (cvar:0.3, my_risk.py:fn)")
    lambdas: tuple[float, ...] = setting((), "λ values of the ablation sweep (none: each dataset's default λ)",
                                         at_least=0)
    settings: dict = setting(help="agent settings of every run (--set KEY=VALUE, --steps; the runs get their own "
                                  "folders, but for the budget's steps and eval_every)", factory=dict)
    run: offline.OfflineConfig = setting(help="the template run: the preset, the episodes and the data of every job",
                                         factory=offline.OfflineConfig)
    workers: int = setting(2, "local worker processes (one BLAS thread each)", at_least=1)
    checkpoint_every: int = setting(1000, "steps between a run's checkpoints, from which a stopped run continues",
                                    at_least=0)
    population: bool = setting(True, "train the seeds of a (dataset, row) as one population (same numbers)")
    share_critic_first: bool = setting(True, "train the critic-first phase once for rows that differ only in their "
                                             "distortion (same numbers)")
    out: str = setting("runs/table", "where the runs, table.md and table.json go")

    def __post_init__(self):
        fields.check(self)

    def jobs(self) -> list:
        """``(row, OfflineConfig, folder)`` of every run; checks every name and setting (nothing runs)."""
        rows = list(dict.fromkeys(tuple(self.rows) + tuple(distortion_rows(self.distortions))))
        check_seeds(self.seeds)
        return make_jobs(self.datasets, rows, self.seeds, Path(self.out), lambdas=self.lambdas or (None,),
                         template=self.run, settings=self.settings)


def run(cfg: SweepConfig, executor: cf.Executor | None = None, log=print) -> dict:
    """Make the datasets, run the jobs not yet done, return the table (``collect``) of every finished one."""
    jobs = cfg.jobs()
    for name in dict.fromkeys(c.dataset for _, c, _ in jobs):  # once, here, rather than in every worker at once
        data.load(name, size=cfg.run.data_size, seed=cfg.run.data_seed)
    sweep(jobs, cfg.workers, executor=executor, log=log, checkpoint_every=cfg.checkpoint_every,
          population=cfg.population, share_critic_first=cfg.share_critic_first)
    return collect(current(jobs))


def distortion_rows(specs) -> list:
    """An O-RAAC row per distortion spec (a built-in, ``file.py:fn`` or ``module:fn``): their names."""
    cfgs = [offline.OfflineConfig(algo="oraac", settings={"distortion": spec}) for spec in specs]  # all checked first
    rows = {cfg.label: dict(algo="oraac", settings={"distortion": cfg.agent.distortion}) for cfg in cfgs}
    ROWS.update(rows)
    return list(rows)


def _value(v) -> str:
    """A setting's value as a folder-name and row-name part: 64, 0.001, 32-32 (a list), cvar:0.1 (no "/")."""
    return "-".join(_value(x) for x in v) if isinstance(v, (list, tuple)) else f"{v:g}" if isinstance(v, float) \
        else str(v).replace("/", "_")


def variant(row: str, cfg: offline.OfflineConfig) -> tuple:
    """``(λ or None, {key: value})``: what makes a job a variant of its row, from its agent settings: the λ of a λ
    sweep, and the sweep's other settings (those that are not the row's own, and not ``BUDGET_SETTINGS``)."""
    own = ROWS[row].get("settings", {})
    rest = {k: v for k, v in sorted(cfg.settings.items()) if k not in own and k != "lam" and k not in BUDGET_SETTINGS}
    return cfg.settings.get("lam"), rest


def job_dir(out: Path, cfg: offline.OfflineConfig, row: str) -> Path:
    """``OUT/<dataset>/<row>[/lam<λ>][/<key><value>...]/seed<k>``.

    A λ equal to the dataset's default is Table 1's own run; each ``--set`` agent setting (but the budget's) adds
    a folder, so a sweep of a setting never touches the runs of another."""
    lam, rest = variant(row, cfg)
    lam = "" if lam is None or lam == default_lam(cfg.dataset, cfg.preset) else f"/lam{lam:g}"
    sets = "".join(f"/{k}{_value(v)}" for k, v in rest.items())
    return Path(out) / cfg.dataset / f"{row}{lam}{sets}" / f"seed{cfg.seed}"


def row_key(row: str, cfg: offline.OfflineConfig) -> str:
    """The table row of a job: ``ROW``, ``ROW λ=x`` for a λ run, plus `` key=value`` per agent setting of the
    sweep (``variant``)."""
    lam, rest = variant(row, cfg)
    return row + ("" if lam is None else f" λ={lam:g}") + "".join(f" {k}={_value(v)}" for k, v in rest.items())


def is_done(folder: Path, cfg: offline.OfflineConfig) -> bool:
    """A finished run of this very config: its results.json's ``config`` is ``cfg.to_dict()`` (the run's settings
    and its agent's whole config), and its last checkpoint has the same agent config. The name of the preset the
    agent's config came from is not compared, its values are: a run keeps its numbers when a preset is renamed
    (Table 1's previous recipe, once ``cpu``, is ``cpu-6k``)."""
    unnamed = lambda c: {k: v for k, v in json.loads(json.dumps(c)).items() if k != "preset"}
    try:
        same = unnamed(json.loads((folder / "results.json").read_text())["config"]) == unnamed(cfg.to_dict())
    except (OSError, ValueError, KeyError):
        return False
    return same and (cfg.agent is None or resumes_at(folder, cfg) is not None)


def current(jobs: list) -> list:
    """The jobs whose runs are finished with today's settings (``is_done``): all a report may show as today's."""
    return [job for job in jobs if is_done(job[2], job[1])]


def resumes_at(folder: Path, cfg: offline.OfflineConfig) -> int | None:
    """The step a run in ``folder`` will continue from: that of a checkpoint with the run's settings, else None."""
    if not checkpoint.exists(folder) or cfg.agent is None:
        return None
    try:
        meta = checkpoint.load_meta(folder)
    except (OSError, ValueError, TinyOraacError):
        return None  # unreadable: the run starts afresh
    same = meta.get("config") == checkpoint.jsonable(cfg.agent.to_dict())
    return int(meta["step"]) if same else None


def _run_unit(unit: list) -> str:
    """One unit of work, in whichever process the executor chose: a run alone (``offline.run``), or the seeds of
    one (dataset, row) as one population (``offline.run_population``: the same per-seed folders and files).
    Returns what the sweep logs of it."""
    cfgs, folders, checkpoint_every = [job[0] for job in unit], [job[1] for job in unit], unit[0][2]
    steps = [resumes_at(folder, cfg) for cfg, folder in zip(cfgs, folders)]
    if len(unit) == 1:
        offline.run(cfgs[0], folders[0], checkpoint_every=checkpoint_every)
    else:
        offline.run_population(cfgs, folders, checkpoint_every=checkpoint_every)
    return ", ".join(str(folder) + ("" if step is None else f" (resumed from its checkpoint at step {step})")
                     for folder, step in zip(folders, steps))


def populations(todo: list, workers: int = 1) -> list:
    """The jobs ``todo`` ((cfg, folder, ...) each) as units of work: the seeds of one (dataset, row, settings), i.e.
    of one folder ``OUT/<dataset>/<row>...``, as one population where the agent allows it (``offline.population_ok``),
    every other job alone. With fewer units than ``workers``, the largest populations are halved to use them all."""
    groups: dict = {}
    for job in todo:   # (cfg, folder, ...)
        groups.setdefault(job[1].parent if offline.population_ok(job[0]) else job[1], []).append(job)
    units = list(groups.values())
    while len(units) < workers and max(map(len, units), default=1) > 1:
        big = max(units, key=len)
        units.remove(big)
        units += [big[:(len(big) + 1) // 2], big[(len(big) + 1) // 2:]]
    return units


def make_jobs(datasets, rows, seeds, out, lambdas=(None,), template: offline.OfflineConfig | None = None,
              settings: dict | None = None) -> list:
    """``(row, OfflineConfig, folder)`` per dataset × row × λ × seed, each job ``dataclasses.replace`` of the
    ``template`` run (default ``OfflineConfig()``) with its dataset, algorithm, seed and agent settings: the
    sweep's ``settings``, then the row's and the λ's; ``seeds`` a list (or a count: 0..N-1)."""
    seeds = range(seeds) if isinstance(seeds, int) else seeds
    template, settings = template or offline.OfflineConfig(), settings or {}
    jobs = []
    for name in datasets:
        for row in rows:
            if row not in ROWS:
                raise TinyOraacError(f"unknown row {row!r}; choose from {list(ROWS)}")
            algo = ROWS[row]["algo"]
            sweep_settings = {} if ALGORITHMS[algo].agent is None else settings   # the behaviour trains nothing
            for lam in lambdas if algo not in ("behavior", "vae", "bear") else (None,):  # no λ there
                own = {**ROWS[row].get("settings", {}), **({} if lam is None else {"lam": lam})}
                for seed in seeds:
                    cfg = dataclasses.replace(template, dataset=name, algo=algo, seed=seed,
                                              settings={**sweep_settings, **own})
                    jobs.append((row, cfg, job_dir(out, cfg, row)))
    return jobs


def sweep(jobs: list, workers: int = 2, executor: cf.Executor | None = None, log=print,
          checkpoint_every: int = 1000, population: bool = True, share_critic_first: bool = True) -> list:
    """Run the jobs not yet done; returns the folders of all jobs. Workers use one BLAS thread each.

    Every run saves a checkpoint every ``checkpoint_every`` steps, from which a run stopped with its worker
    continues (bit for bit the uninterrupted run) when the sweep, or the executor, runs it again. With
    ``share_critic_first`` the critic-first phase of runs that differ only in distortion is trained once and
    forked first (``critic_first.py``); with ``population`` the seeds of a (dataset, row) then train as one
    population (``populations``); the same numbers and files either way. Ctrl-C or one job interrupted stops
    all local jobs as one run (``process.Pool``)."""
    todo = [(cfg, folder, checkpoint_every) for _, cfg, folder in jobs if not is_done(folder, cfg)]
    phases = critic_first.twins([(cfg, folder) for cfg, folder, _ in todo]) if share_critic_first else []
    units = populations(todo, workers) if population else [[job] for job in todo]
    where = f"{workers} worker(s)" if executor is None else getattr(executor, "description", "the given executor")
    log(f"{len(jobs)} runs: {len(jobs) - len(todo)} already done, {len(todo)} to run on {where}"
        + (f" as {len(units)} jobs (populations of seeds)" if len(units) < len(todo) else "")
        + (f"; first the critic-first phase once for {sum(map(len, phases))} of them ({len(phases)} jobs)"
           if phases else ""))
    stages = [[(_run_phase, (group, checkpoint_every)) for group in phases],   # the forks before the runs
              [(_run_unit, (unit,)) for unit in units]]
    if executor is None and workers <= 1:
        for stage in stages:
            for i, (fn, args) in enumerate(stage):
                log(f"[{i + 1}/{len(stage)}] {fn(*args)}")
    elif any(stages):
        process.one_blas_thread(force=True)  # inherited by the spawned workers before they import NumPy
        own, ex = executor is None, executor or process.Pool(workers)
        try:
            for stage in stages:
                futures = [ex.submit(fn, *args) for fn, args in stage]
                for i, f in enumerate(cf.as_completed(futures)):
                    log(f"[{i + 1}/{len(stage)}] {f.result()}")
        except KeyboardInterrupt:  # Ctrl-C here, or a job interrupted: in the pool, all save and stop, none starts
            if own:
                ex.stop()
            raise
        finally:
            if own:
                ex.shutdown(cancel_futures=True)
    return [folder for _, _, folder in jobs]


def _run_phase(group: list, checkpoint_every: int) -> str:
    """One critic-first phase for a group of runs (``critic_first.share``), in whichever process ran it."""
    return critic_first.share(group, checkpoint_every=checkpoint_every)


def finished(jobs: list):
    """``(row key, cfg, results.json)`` of each finished job, whatever made it (``current`` keeps today's runs)."""
    for row, cfg, folder in jobs:
        try:
            res = json.loads((folder / "results.json").read_text())
        except OSError:                  # none, or unreadable: not a finished run
            continue
        yield row_key(row, cfg), cfg, res


def load_runs(jobs: list) -> dict:
    """``{dataset: {row: [results.json of each finished seed]}}``."""
    runs: dict = {}
    for key, cfg, res in finished(jobs):
        runs.setdefault(cfg.dataset, {}).setdefault(key, []).append(res)
    return runs


def write_figures(jobs: list, out: Path, runs: dict | None = None, prefix: str = "") -> list:
    """learning_curves.png, risk_histograms.png (medium_hist) and, for a λ sweep, lambda_ablation.png in ``out``,
    each name after ``prefix``; ``runs``: the finished runs to draw (default ``load_runs(jobs)``)."""
    from ..plots import close, offline as plots_offline  # matplotlib only when figures are asked for
    runs, paths = load_runs(jobs) if runs is None else runs, [Path(out) / f"{prefix}learning_curves.png"]
    close(plots_offline.learning_curves(runs, paths[0]))
    if any(r in rows for rows in runs.values() for r in ("O-RAAC_0.1", "O-D4PG")):
        paths.append(Path(out) / f"{prefix}risk_histograms.png")
        close(plots_offline.risk_histograms(runs, path=paths[-1]))
    points: dict = {}                    # {(row, dataset): {λ: [selected CVaR_0.1 per seed]}}, λ runs only
    for key, cfg, res in finished(jobs):
        if " λ=" in key:    # a λ run: its row without the λ, by dataset
            lam = cfg.agent.lam
            points.setdefault((key.replace(f" λ={lam:g}", ""), cfg.dataset), {}).setdefault(lam, []).append(
                res["selected"]["cvar_0.1"])
    if points:                           # a series per dataset (and per row, when several rows have λ runs)
        rows = list(dict.fromkeys(row for row, _ in points))
        series = {name + (f" {row}" if len(rows) > 1 else ""): v for (row, name), v in points.items()}
        behaviour = {key: mean_std([r["selected"]["cvar_0.1"] for r in runs[name][plots_offline.BEHAVIOUR]])["mean"]
                     for key, (_, name) in zip(series, points) if plots_offline.BEHAVIOUR in runs.get(name, {})}
        paths.append(Path(out) / f"{prefix}lambda_ablation.png")
        close(plots_offline.lambda_ablation(series, paths[-1], title=f"{', '.join(rows)}: CVaR$_{{0.1}}$ of the "
                                            f"selected policy ({jobs[0][1].final_episodes} episodes) against λ",
                                            reference=behaviour))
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
