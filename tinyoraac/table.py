"""``python -m tinyoraac.table``: the sweep behind Table 1 (datasets × algorithms × seeds), printed beside the paper.

    python -m tinyoraac.table                                   # all six datasets, all rows, 5 seeds
    python -m tinyoraac.table --datasets hopper-medium --rows O-RAAC_0.1 O-D4PG --seeds 3 --steps 5000
    python -m tinyoraac.table --lambdas 0.05 0.1 0.25 0.5 1.0 --rows O-RAAC_0.1     # the λ ablation
    python -m tinyoraac.table --rows O-RAAC_0.1 O-D4PG --set batch_size=64        # an agent setting, own folders
    python -m tinyoraac.table --executor dask --address tcp://HOST:8786 --out /shared/table   # on a Dask cluster

The sweep is ``tinyoraac/experiments/table.py`` (``from tinyoraac import table`` gives its functions too); this is
its command line, the entry point that sets the process-wide settings first (one BLAS thread per run). With
``--executor dask`` the runs go to the workers of a Dask scheduler (``experiments/cluster.py``, docs/cluster.md).
"""
from __future__ import annotations

from .lib import process

if __name__ == "__main__":
    process.start()  # one BLAS thread, glibc keeps freed memory: before NumPy is imported

import argparse  # noqa: E402
from pathlib import Path  # noqa: E402

from . import data  # noqa: E402
from .experiments import cluster  # noqa: E402  (imports Dask only when --executor dask asks for it)
from .experiments.algorithms import BUDGETS  # noqa: E402
from .experiments.table import *  # noqa: E402,F401,F403  (the sweep's names, for ``from tinyoraac import table``)
from .experiments.table import (MAIN_DATASETS, ROWS, collect, distortion_rows, make_jobs, markdown, sweep,  # noqa: E402
                                write_figures)
from .utils import TinyOraacError, atomic_write, parse_settings, write_json  # noqa: E402


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m tinyoraac.table", description=__doc__.splitlines()[0])
    p.add_argument("--datasets", nargs="*", default=list(MAIN_DATASETS),
                   help="dataset names (default: Table 1's six; the paper's penalties: NAME-paper)")
    p.add_argument("--rows", nargs="*", default=list(ROWS), help=f"rows (default: all of {list(ROWS)})")
    p.add_argument("--distortion", nargs="*", default=[], metavar="SPEC",
                   help="add an O-RAAC row per distortion (cvar:0.3, my_risk.py:fn, module:fn)")
    p.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per (dataset, row)")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (one BLAS thread each)")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="where the runs go: a local process pool of --workers (default) or a Dask cluster")
    p.add_argument("--address", metavar="tcp://HOST:PORT", help="the Dask scheduler (with --executor dask)")
    p.add_argument("--scheduler-file", metavar="PATH",
                   help="or the file the scheduler wrote (dask scheduler --scheduler-file PATH; SLURM set-ups)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="how long to try to reach the scheduler (default 10)")
    p.add_argument("--checkpoint-every", type=int, default=1000, metavar="STEPS",
                   help="steps between a run's checkpoints, from which a stopped run continues (default 1000)")
    p.add_argument("--steps", type=int, default=None, help="gradient steps per run (default: the preset's)")
    p.add_argument("--preset", default="cpu", help=f"one of {sorted(BUDGETS)}")
    p.add_argument("--lambdas", type=float, nargs="*", default=None, help="λ values: the ablation sweep")
    p.add_argument("--eval-every", type=int, default=None, help="steps between evaluations (default steps/20)")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--final-episodes", type=int, default=100)
    p.add_argument("--data-size", type=int, default=data.DEFAULT_SIZE)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="agent",
                   help="an agent setting for every run, e.g. --set batch_size=64 --set actor_hidden=[32,32] "
                        "(repeatable; the runs go to their own folders)")
    p.add_argument("--no-population", action="store_true",
                   help="train every seed alone (default: the seeds of a (dataset, row) as one population, "
                        "the same numbers and files)")
    p.add_argument("--out", default="runs/table", help="output folder")
    p.add_argument("--no-figures", action="store_true", help="write the table only")
    p.add_argument("--report-only", action="store_true", help="run nothing: the table of the runs finished so far")
    a = p.parse_args(argv)
    if a.executor == "local" and (a.address or a.scheduler_file):
        p.exit(2, "error: --address and --scheduler-file are for --executor dask\n")
    if a.checkpoint_every < 1:
        p.exit(2, "error: --checkpoint-every must be at least 1\n")
    client = None
    if a.executor == "dask":
        a.out = str(Path(a.out).resolve())  # the workers write there: a relative path would be theirs, not ours
    try:
        rows = list(dict.fromkeys(a.rows + distortion_rows(a.distortion)))
        agent = parse_settings(a.agent, "a field of tinyoraac.oraac.Config (or of the row's algorithm)")
        jobs = make_jobs(a.datasets, rows, a.seeds, Path(a.out), lambdas=a.lambdas or (None,), steps=a.steps,
                         preset=a.preset, eval_every=a.eval_every, eval_episodes=a.eval_episodes, final_episodes=a.final_episodes,
                         data_size=a.data_size, agent=agent)
        if not a.report_only:
            if a.executor == "dask":
                client = cluster.connect(a.address, a.scheduler_file, a.connect_timeout)
            for name in a.datasets:  # make missing datasets once, here, rather than in every worker at once
                data.load(name, size=a.data_size)
            executor = cluster.DaskExecutor(client) if client is not None else None
            sweep(jobs, a.workers, executor=executor, checkpoint_every=a.checkpoint_every,
                  population=not a.no_population)
    except cluster.ClusterError as e:
        p.exit(2, f"error: {e}\n")
    except TinyOraacError as e:
        raise SystemExit(f"error: {e}")
    except KeyboardInterrupt:
        if client is None:  # the local sweep: as before
            raise
        p.exit(130, "interrupted: the runs already on the workers finish and keep their results; run the command "
                    "again to continue the others\n")
    except Exception as e:
        if client is None or cluster.failure(e) is None:
            raise
        raise SystemExit(f"error: {cluster.failure(e)}")
    finally:
        if client is not None:
            client.close()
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
