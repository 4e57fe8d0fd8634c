"""``python -m tinyoraac.budget``: the CPU-budget study, replayed on a finished Table 1 sweep (nothing is trained).

    python -m tinyoraac.budget                              # runs/table, O-RAAC_0.1 against O-D4PG, all datasets
    python -m tinyoraac.budget --budgets 600 1200 3000 6000 --rows O-RAAC_0.1 O-D4PG O-WCPG

The study is ``tinyoraac/experiments/budget.py`` (``from tinyoraac import budget`` gives its functions too).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from .experiments.budget import *  # noqa: F401,F403  (the study's names, for ``from tinyoraac import budget``)
from .experiments.budget import ROWS, load, markdown, study
from .utils import TinyOraacError, write_json


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m tinyoraac.budget", description=__doc__.split("\n")[0])
    p.add_argument("--out", default="runs/table", help="the sweep folder of python -m tinyoraac.table")
    p.add_argument("--datasets", nargs="*", default=None)
    p.add_argument("--rows", nargs="*", default=list(ROWS))
    p.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per (dataset, row), as the sweep's")
    p.add_argument("--budgets", type=int, nargs="*", default=[600, 1200, 1800, 3000, 4500, 6000])
    a = p.parse_args(argv)
    if any(B <= 0 for B in a.budgets):
        p.error("budgets must be positive numbers of gradient steps")
    try:
        result = study(load(Path(a.out), a.datasets, a.rows, a.seeds), sorted(a.budgets))
    except TinyOraacError as e:
        p.exit(2, f"error: {e}\n")
    text = markdown(result)
    print(text)
    (Path(a.out) / "budget.md").write_text(text)
    write_json(Path(a.out) / "budget.json", {"budgets": sorted(a.budgets), "datasets": result})
    print(f"wrote {Path(a.out) / 'budget.md'} and budget.json")


if __name__ == "__main__":
    main()
