"""``python -m tinyoraac.table``: the sweep behind Table 1 (datasets × algorithms × seeds), printed beside the paper.

    python -m tinyoraac.table                                   # all six datasets, all rows, seeds 0-4
    python -m tinyoraac.table --datasets hopper-medium --rows O-RAAC_0.1 O-D4PG --seeds 0 1 2 --steps 5000
    python -m tinyoraac.table --lambdas 0.05 0.1 0.25 0.5 1.0 --rows O-RAAC_0.1     # the λ ablation
    python -m tinyoraac.table --rows O-RAAC_0.1 O-D4PG --set batch_size=64        # an agent setting, own folders
    python -m tinyoraac.table --executor dask --address tcp://HOST:8786 --out /shared/table   # on a Dask cluster

The sweep is ``tinyoraac/experiments/table.py`` (``from tinyoraac.experiments import table``); this is
its command line, whose options are the fields of ``SweepConfig``, of its template run (``OfflineConfig``: preset,
episodes, data) and the agent's budget (``--steps``, ``--eval-every``; any other agent field by ``--set``), made by
``lib/cli.py`` from the fields' help lines and domains. It sets the
process-wide settings first (one BLAS thread per run). Running the same command again continues the sweep:
finished runs are skipped, stopped ones resume from their checkpoints (``--resume`` insists that there is a sweep
in ``--out`` to continue). With ``--executor dask`` the runs go to the workers of a Dask scheduler
(``experiments/cluster.py``, docs/cluster.md).
"""
from __future__ import annotations

from .lib import process

if __name__ == "__main__":
    process.start()  # one BLAS thread, glibc keeps freed memory: before NumPy is imported

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import shlex  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from .experiments import cluster  # noqa: E402  (imports Dask only when --executor dask asks for it)
from . import oraac  # noqa: E402
from .experiments.algorithms import config_classes  # noqa: E402
from .experiments.offline import PRESETS, OfflineConfig  # noqa: E402
from .experiments.table import (BUDGET_SETTINGS, ROWS, SweepConfig, collect, current, is_done, markdown,  # noqa: E402
                                run, write_figures)
from .lib import cli  # noqa: E402
from .training import checkpoint  # noqa: E402
from .utils import atomic_write, write_json  # noqa: E402

PROG = "python -m tinyoraac.table"
OPTIONS = [f.name for f in dataclasses.fields(SweepConfig) if f.name not in ("settings", "run", "out")]
RUN = ["preset", "eval_episodes", "final_episodes", "data_size", "data_seed"]   # the template run's options


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description=__doc__.splitlines()[0])
    cli.add_fields(p, SweepConfig, OPTIONS, flags={"distortions": "--distortion"},
                   help={"rows": f"rows of the table: any of {list(ROWS)}"}, positive=("checkpoint_every",))
    cli.add_fields(p, OfflineConfig, RUN)
    cli.add_fields(p, oraac.Config, list(BUDGET_SETTINGS), positive=BUDGET_SETTINGS,
                   help={"steps": "gradient steps per run (default: the preset's, 6,000 for cpu)",
                         "eval_every": "steps between evaluations (default: steps / 20)"})
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="agent",
                   help="an agent setting for every run, converted by its type, e.g. --set batch_size=64 "
                        "--set actor_hidden=[32,32] (repeatable; the runs go to their own folders)")
    p.add_argument("--out", default=SweepConfig.out, metavar="DIR",
                   help=f"where the runs, table.md and table.json go (default: {SweepConfig.out})")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep saved in --out (running the same command again does so too; with "
                        "--resume it is an error when --out holds none of its runs)")
    p.add_argument("--report-only", action="store_true", help="run nothing: the table of the runs finished so far")
    p.add_argument("--no-figures", action="store_true", help="write the table only")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="where the runs go: local, a process pool of --workers, or dask, the workers of a Dask "
                        "scheduler (default: local)")
    p.add_argument("--address", metavar="tcp://HOST:PORT", help="the Dask scheduler (with --executor dask)")
    p.add_argument("--scheduler-file", metavar="PATH",
                   help="or the file the scheduler wrote (dask scheduler --scheduler-file PATH; SLURM set-ups)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="how long to try to reach the scheduler (default: 10)")
    cli.add_cache(p)
    return p


def setup(argv=None) -> tuple:
    """``(SweepConfig, jobs, args, Dask client or None)`` from the command line, every name and value checked and
    the scheduler reached: nothing has run yet."""
    a = parser().parse_args(argv)
    if a.executor == "local" and (a.address or a.scheduler_file):
        raise cli.UsageError("--address and --scheduler-file are for --executor dask")
    out = Path(a.out).resolve() if a.executor == "dask" else Path(a.out)  # Dask workers write there: not relative
    with cli.usage():
        settings = {**cli.given(a, oraac.Config, list(BUDGET_SETTINGS)),
                    **cli.settings(a.agent, config_classes(), what="a field of oraac.Config (or of the row's algorithm)")}
        cfg = SweepConfig(**cli.given(a, SweepConfig, OPTIONS), settings=settings,
                          run=OfflineConfig(**cli.given(a, OfflineConfig, RUN)), out=str(out))
        jobs = cfg.jobs()
        if a.resume and not any((f / "results.json").exists() or checkpoint.exists(f) for _, _, f in jobs):
            raise cli.nothing_to_resume(out, "run of this sweep")
        client = None  # a scheduler that cannot be reached is a wrong --address: checked here too
        if not a.report_only and a.executor == "dask":
            client = cluster.connect(a.address, a.scheduler_file, a.connect_timeout)
        if not a.report_only:
            cli.check_out(out)
        cli.use_cache(a.cache)
    return cfg, jobs, a, client


def _main(argv=None) -> int:
    cfg, jobs, a, client = setup(argv)
    if not a.report_only:
        try:
            run(cfg, executor=cluster.DaskExecutor(client) if client is not None else None)
        except KeyboardInterrupt:
            raise KeyboardInterrupt("interrupted: finished runs are kept and stopped ones saved in their checkpoints;"
                                    " run the same command again to continue") from None
        except Exception as e:
            if client is None or cluster.failure(e) is None:
                raise
            raise cluster.ClusterError(cluster.failure(e)) from None
        finally:
            if client is not None:
                client.close()
    today = current(jobs)      # runs made with other settings (flags or defaults) are not today's results
    done = {folder for _, _, folder in today}
    stale = [(folder, job) for _, job, folder in jobs if (folder / "results.json").is_file() and folder not in done]
    out = Path(cfg.out)
    if a.report_only and not today:       # a report of nothing: an error, and nothing is written
        raise cli.UsageError(f"--report-only: nothing to report in {out}: none of the {len(jobs)} run(s) of this "
                             "selection has finished with these settings" + (
                                 f", but {len(stale)} finished run(s) there were made otherwise"
                                 + _stale_note(stale, cfg, a) if stale else
                                 "; give the --out of a sweep, or run without --report-only to make them"))
    table = collect(today)
    text = markdown(table)
    print(text)
    command = " ".join([PROG, *(argv if argv is not None else sys.argv[1:])])
    replaced = _report_of_another_selection(out / "table.json", sweep_dict(cfg))
    atomic_write(out / "table.md", lambda tmp: Path(tmp).write_text(text))
    write_json(out / "table.json", {"command": command, "config": sweep_dict(cfg),
                                    "datasets": {k: {"algorithms": v} for k, v in table.items()}})
    figures = write_figures(today, out) if not a.no_figures else []
    print(f"wrote {out}/table.md, {out}/table.json" + "".join(f", {p.name}" for p in figures))
    if stale:      # only with --report-only (a sweep has made them again with today's settings)
        print(f"note: {len(stale)} finished run(s) in {out} are not in this report" + _stale_note(stale, cfg, a))
    if replaced:   # the report of each selection is its own; the runs behind the old one are all still there
        print(f"note: these replace the report of `{replaced}` (another selection of runs); that command with "
              f"--report-only remakes it from its runs, which are untouched")
    return 0


HOW = ("workers", "checkpoint_every", "population", "share_critic_first", "out")   # how a sweep runs, not what


def sweep_dict(cfg: SweepConfig) -> dict:
    """What table.json records of a sweep: its fields, the template run's options (``RUN``)."""
    own = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.name != "run"}
    return {**own, "run": {k: getattr(cfg.run, k) for k in RUN}}


def made_with(folder: Path, cfg: OfflineConfig) -> dict | None:
    """The options (the template run's ``RUN`` and the budget's steps and eval_every) other than ``cfg``'s with
    which the finished run in ``folder`` was made, fewest first: ``{}`` for today's run, None when no options
    make it one (a default changed since, or a redesign). Another preset is tried too: a run made before a preset
    changed is often another preset's today (Table 1's previous recipe is ``cpu-6k``)."""
    try:
        saved = json.loads((folder / "results.json").read_text())["config"]
        mine = json.loads(json.dumps(cfg.to_dict()))
        changes = {k: saved[k] for k in RUN if saved[k] != mine[k] and k != "preset"}   # a preset by its values
        for tried in [changes] + [{**changes, "preset": p} for p in PRESETS if p != cfg.preset]:
            budget = _budget_of(folder, saved, dataclasses.replace(cfg, **tried))
            if budget is not None:
                return {**tried, **budget}
        return None
    except (OSError, ValueError, KeyError, TypeError, cli.TinyOraacError):
        return None


def _budget_of(folder: Path, saved: dict, cfg: OfflineConfig) -> dict | None:
    """The budget settings (steps, eval_every) other than ``cfg``'s that make ``cfg`` the run in ``folder``, or
    None if none do."""
    mine = json.loads(json.dumps(cfg.to_dict()))
    budget = {k: saved["agent"][k] for k in BUDGET_SETTINGS
              if cfg.agent is not None and saved["agent"][k] != mine["agent"][k]}
    remake = lambda b: dataclasses.replace(cfg, settings={**cfg.settings, **b})
    if "eval_every" in budget and "steps" in budget and is_done(folder, remake({"steps": budget["steps"]})):
        del budget["eval_every"]            # eval_every follows steps
    return budget if is_done(folder, remake(budget)) else None


def _report_command(cfg: SweepConfig, a, changes: dict) -> str:
    """The ``--report-only`` command of the sweep ``cfg`` with the options ``changes`` in place of its own."""
    parts, default, default_run = ["--report-only"] + (["--no-figures"] if a.no_figures else []), SweepConfig(), \
        OfflineConfig()
    options = [(f.name, getattr(cfg, f.name), getattr(default, f.name)) for f in dataclasses.fields(SweepConfig)
               if f.name in OPTIONS and f.name not in HOW]
    options += [(k, getattr(cfg.run, k), getattr(default_run, k)) for k in RUN]
    options += [(k, cfg.settings.get(k), None) for k in BUDGET_SETTINGS if k in cfg.settings or k in changes]
    for name, value, default_value in options:
        value = changes.get(name, value)
        if value == default_value or value is None:
            continue
        parts.append("--distortion" if name == "distortions" else "--" + name.replace("_", "-"))
        parts += map(str, value) if isinstance(value, (tuple, list)) else [str(value)]
    parts += [f"--set {k}={v if isinstance(v, str) else json.dumps(v, separators=(',', ':'))}"
              for k, v in sorted(cfg.settings.items()) if k not in BUDGET_SETTINGS]
    parts += ["--out", cfg.out] if cfg.out != default.out else []
    return " ".join([PROG] + [shlex.quote(p) if not p.startswith("--set ") else "--set " + shlex.quote(p[6:])
                              for p in parts])


def _stale_note(stale: list, cfg: SweepConfig, a) -> str:
    """``: `` and what the runs ``stale`` ((folder, cfg) each, finished with other settings) were made with, and
    the command that reports them, per group of the same settings (never a command that trains them again)."""
    groups: dict = {}
    for folder, job in stale:
        changes = made_with(folder, job)
        groups.setdefault(None if changes is None else json.dumps(changes), []).append(folder)
    lines = []
    for key, folders in sorted(groups.items(), key=lambda kv: (kv[0] is None, -len(kv[1]))):
        shown = ", ".join(map(str, folders[:3])) + (", ..." if len(folders) > 3 else "")
        were = f"{len(folders)} {'was' if len(folders) == 1 else 'were'} made with other"
        if key is None:
            lines.append(f"{were} defaults (a default of the recipe changed since, or the dataset was redesigned), "
                         f"which no option reproduces: {shown}")
        else:
            flags = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in json.loads(key).items())
            lines.append(f"{were} options ({flags}): {shown}; `{_report_command(cfg, a, json.loads(key))}` "
                         "reports them")
    return ": " + "; ".join(lines)


def _report_of_another_selection(path: Path, config: dict) -> str | None:
    """The command of the report at ``path`` if it was made for another selection of runs than ``config``'s."""
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    which = lambda c: {k: v for k, v in json.loads(json.dumps(c)).items() if k not in HOW}
    return old.get("command", "an earlier command") if which(old.get("config", {})) != which(config) else None


def main(argv=None) -> int:
    return cli.command(_main, argv, prog=PROG)


if __name__ == "__main__":
    raise SystemExit(main())
