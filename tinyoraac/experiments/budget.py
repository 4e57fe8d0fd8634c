"""The CPU-budget study (issue 5, item 5): what a shorter training budget would have given, read from finished runs.

The command is ``python -m tinyoraac.budget`` (``tinyoraac/budget.py``).
Every run of ``python -m tinyoraac.table`` evaluates its policy every ``eval_every`` gradient steps on 20
episodes (Appendix "MuJoCo") and keeps the checkpoint with the best CVaR_0.1 (``loop.train``: the first of
equal values). A run's first B steps do not depend on its budget (same seed, same data, same updates) when its
phases are fixed, so the evaluations up to step B are what a run stopped at B would have seen. At Table 1's recipe
the critic-first phase and the first evaluation are shares of the steps (``AgentConfig.PHASES``), so a shorter
budget is another recipe: replay runs made with ``--preset cpu-6k`` (docs/results.md's study) or with the phases
given (``--set critic_first=... --set eval_start=...``), not the preset's own, except that a real run with budget B
evaluates every B/20 steps (``eval_every`` is derived from the budget) and so has more candidates to select
from; the replay is therefore a slight under-estimate for small B. For each budget B (best a multiple of the
runs' ``eval_every``) this replays the selection on the evaluations at steps ≤ B, without training anything:

* ``selected``: CVaR_0.1 and mean (20 episodes) of the checkpoint the selection would keep at budget B;
* ``last``: the evaluation at step B (what stopping at B without selection gives).

The 20-episode figure of a *selected* checkpoint is biased upwards (it is a maximum over noisy estimates); the
runs' own 100-episode re-evaluation at the full budget measures that bias, printed as ``bias``. Budgets are
compared on the same footing, so the bias does not favour one budget, but read absolute values with it in mind.
Runtime scales with the steps; the estimate printed is ``runtime_s · B / steps`` of the finished runs.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..metrics import mean_std
from ..utils import TinyOraacError

ROWS = ("O-RAAC_0.1", "O-D4PG")


def replay(evals: list, budget: int) -> dict:
    """The selection of a run with budget ``budget``: ``{"selected": eval, "last": eval}`` of evals at step ≤ B.

    ``evals`` are a run's evaluations in step order; the best ``cvar_0.1`` wins, the earliest of equal values
    (as ``loop.train`` keeps it)."""
    seen = [e for e in evals if e["step"] <= budget]
    if not seen:
        raise TinyOraacError(f"no evaluation at or before step {budget}: the first is at step "
                             f"{evals[0]['step'] if evals else 'none'}; choose a larger budget")
    best = seen[0]
    for e in seen[1:]:
        if e["cvar_0.1"] > best["cvar_0.1"]:
            best = e
    return {"selected": best, "last": seen[-1]}


def load(sweep: Path, datasets=None, rows=ROWS, seeds=range(5)) -> dict:
    """``{dataset: {row: [results.json of each finished seed]}}``: ``table.load_runs`` of the sweep's own jobs
    for the ``seeds`` given (a list of seeds, as ``--seeds``)."""
    from . import table  # the sweep's folder layout and reader, not a copy of them
    sweep, seeds = Path(sweep), [int(s) for s in seeds]
    if not sweep.is_dir():
        raise TinyOraacError(f"no sweep folder {sweep}: run `python -m tinyoraac.table --out {sweep}` first")
    runs = table.load_runs(table.make_jobs(list(datasets or table.MAIN_DATASETS), list(rows), seeds, sweep))
    if not runs:
        raise TinyOraacError(f"no finished runs of rows {list(rows)} with seeds {seeds} under {sweep}")
    return runs


def steps_of(results: dict) -> int:
    """The gradient steps of a run from its results.json: its agent's (older runs recorded them beside it)."""
    config = results["config"]
    agent = config.get("agent") or {}
    return int(agent["steps"] if "steps" in agent else config["steps"])


def study(runs: dict, budgets) -> dict:
    """``{dataset: {row: {"n", "budgets": {B: {"selected": {m: mean_std}, "last": ..., "minutes"}}, "bias"}}}``."""
    result: dict = {}
    for ds, rows in runs.items():
        for row, seeds in rows.items():
            steps = min(steps_of(s) for s in seeds)
            cell = {"n": len(seeds), "budgets": {}}
            for B in budgets:
                if B > steps:
                    continue
                picks = [replay(s["evals"], B) for s in seeds]
                cell["budgets"][B] = {
                    kind: {m: mean_std([p[kind][m] for p in picks]) for m in ("cvar_0.1", "mean")}
                    for kind in ("selected", "last")}
                cell["budgets"][B]["minutes"] = float(np.median([s["runtime_s"] * B / steps_of(s)
                                                                for s in seeds]) / 60)
            full = [replay(s["evals"], steps_of(s))["selected"]["cvar_0.1"] - s["selected"]["cvar_0.1"]
                    for s in seeds]
            cell["bias"] = mean_std(full)   # 20-episode value of the selection minus its 100-episode value
            result.setdefault(ds, {})[row] = cell
    return result


def markdown(result: dict) -> str:
    """One block per dataset: a row per budget, selected CVaR_0.1 / mean of each algorithm, mean (std)."""
    lines = []
    for ds, rows in result.items():
        names = list(rows)
        budgets = sorted({B for c in rows.values() for B in c["budgets"]})
        lines += [f"\n**{ds}** (20-episode CVaR_0.1 / mean of the checkpoint selected within the budget; "
                  + ", ".join(f"{r}: n = {rows[r]['n']}, bias {rows[r]['bias']['mean']:+.0f}" for r in names) + ")\n",
                  "| budget (steps) | ≈ min per run | " + " | ".join(names) + " |",
                  "|---|---|" + "---|" * len(names)]
        for B in budgets:
            cells, mins = [], []
            for r in names:
                b = rows[r]["budgets"].get(B)
                if b is None:
                    cells.append("–")
                    continue
                c, m = b["selected"]["cvar_0.1"], b["selected"]["mean"]
                cells.append(f"{c['mean']:.0f} ({c['std']:.0f}) / {m['mean']:.0f} ({m['std']:.0f})")
                mins.append(b["minutes"])
            lines.append(f"| {B} | {max(mins):.1f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
