"""Write each assignment's ``reference.json``: the τ of ``formulas.py`` on a grid of u, at the stored parameters.

    python -m tinyoraac.coursework._make_reference          # rewrites assignments/*/reference.json

Run by the teacher whenever a formula or its stored values change. The file documents the numbers the
instructions quote (τ on 101 values of u); the grader never reads it: it computes every expected τ from
``formulas.py``, at the stored values and at values drawn fresh for each grading run.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from . import formulas

HERE = Path(__file__).parent / "assignments"
GRID = [i / 100 for i in range(101)]            # u = 0, 0.01, ..., 1 (both ends included)


def make(name: str) -> dict:
    """``{"u": [...], "functions": {fn: {"param": p, "tau": {"value": [τ...]}}}}`` for one assignment."""
    out = {"u": GRID, "functions": {}}
    for fn, formula in formulas.of(name).items():
        tau = {repr(float(v)): [round(formula.beta(u, v), 12) for u in GRID] for v in formula.param.stored}
        assert all(math.isfinite(t) for ts in tau.values() for t in ts)
        out["functions"][fn] = {"param": formula.param.name, "tau": tau}
    return out


def main() -> None:
    for name in formulas.FORMULAS:
        path = HERE / name / "reference.json"
        path.write_text(json.dumps(make(name), indent=1) + "\n")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
