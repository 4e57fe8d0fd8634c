"""``python -m tinyoraac.budget``: the CPU-budget study, replayed on a finished Table 1 sweep (nothing is trained).

    python -m tinyoraac.budget                              # runs/table, O-RAAC_0.1 against O-D4PG, all datasets
    python -m tinyoraac.budget --budgets 600 1200 3000 6000 --rows O-RAAC_0.1 O-D4PG O-WCPG
    python -m tinyoraac.budget --sweep runs/table --seeds 0 1 2 --out runs/budget   # read one folder, write another

Reads the sweep folder ``--sweep`` (default runs/table) and writes budget.md and budget.json into ``--out``
(default: the sweep folder). The study is ``tinyoraac/experiments/budget.py`` (``from tinyoraac.experiments
import budget``).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from .experiments.budget import ROWS, load, markdown, study
from .lib import cli
from .utils import TinyOraacError, check_seeds, write_json

PROG = "python -m tinyoraac.budget"
BUDGETS = (600, 1200, 1800, 3000, 4500, 6000)


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description=__doc__.split("\n")[0])
    p.add_argument("--sweep", default="runs/table", metavar="DIR",
                   help="the sweep folder of python -m tinyoraac.table to read (default: runs/table)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="folder to write budget.md and budget.json into (default: the --sweep folder)")
    p.add_argument("--datasets", nargs="+", default=None, metavar="NAME",
                   help="datasets of the sweep to read (default: Table 1's six)")
    p.add_argument("--rows", nargs="+", default=list(ROWS), metavar="ROW",
                   help=f"rows of the table to compare (default: {' '.join(ROWS)})")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4], metavar="SEED",
                   help="the sweep's seeds to read, each once (default: 0 1 2 3 4)")
    p.add_argument("--budgets", nargs="+", type=int, default=list(BUDGETS), metavar="N",
                   help=f"budgets in gradient steps, each ≥ 1 (default: {' '.join(map(str, BUDGETS))})")
    return p


def check(a: argparse.Namespace) -> Path:
    """Every option before any reading: names known, seeds ≥ 0 and distinct, budgets ≥ 1, the sweep a folder,
    the output writable; a cli.UsageError naming the value otherwise. Returns the output folder."""
    from .envs.mujoco import dataset_spec
    from .experiments import table
    bad = [r for r in a.rows if r not in table.ROWS]
    if bad:
        raise cli.UsageError(f"--rows: unknown row(s) {bad}; choose from {list(table.ROWS)}")
    for name in a.datasets or []:
        try:
            dataset_spec(name)
        except TinyOraacError as e:
            raise cli.UsageError(f"--datasets {name}: {e}") from None
    try:
        check_seeds(a.seeds)
    except TinyOraacError as e:
        raise cli.UsageError(f"--seeds {' '.join(map(str, a.seeds))}: {e}") from None
    if any(B < 1 for B in a.budgets):
        raise cli.UsageError(f"--budgets {' '.join(map(str, a.budgets))}: budgets are numbers of gradient steps, "
                             f"each at least 1")
    sweep = Path(a.sweep)
    if not sweep.is_dir():
        raise cli.UsageError(f"--sweep {sweep}: no sweep folder there; run `python -m tinyoraac.table --out {sweep}` "
                             f"first, or give --sweep the folder of one")
    return cli.check_out(a.out if a.out is not None else sweep)


def _main(argv) -> int:
    a = parser().parse_args(argv)
    out = check(a)
    budgets = sorted(set(a.budgets))
    result = study(load(Path(a.sweep), a.datasets, a.rows, a.seeds), budgets)
    text = markdown(result)
    print(text)
    out.mkdir(parents=True, exist_ok=True)
    (out / "budget.md").write_text(text)
    write_json(out / "budget.json", {"budgets": budgets, "datasets": result})
    print(f"wrote {out / 'budget.md'} and budget.json")
    return 0


def main(argv=None) -> int:
    return cli.command(_main, argv, prog=PROG)


if __name__ == "__main__":
    raise SystemExit(main())
