"""Does O-RAAC's critic know the tail, and does its choice show it? Three goals read from a finished Table 1 sweep.

Nothing is trained here. The three goals, per dataset:

1. **critic**: the selected O-RAAC_0.1 critics capture at least 60 % of the true mean − CVaR_0.1 gap at risky
   dataset states, and their CVaR_0.1 error is at most a third of that gap (averaged over the seeds). The numbers
   are the ``fidelity_selected.json`` that ``python -m tinyoraac.fidelity`` writes into each run folder
   (``experiments/fidelity.py``: learned Z(s, π(s); τ) against rollouts of π from the same MuJoCo state).
2. **choice**: O-RAAC_0.1's CVaR_0.1 above O-D4PG's by more than the larger of their two stds over seeds; O-D4PG's
   mean at or above O-RAAC's; O-RAAC's selected policies taking the smaller share of risky steps (Section 4.2's
   claim, the paper's risky-step figure). Met on a dataset when all three hold.
3. **peer**: O-RAAC_0.1's CVaR_0.1 at least a peer's at the same budget (d3rlpy's IQL, one seed,
   ``benchmarks/peer_d3rlpy.py``).

The choice and peer goals ask for at least ``NEEDED`` of the six datasets; the critic goal for every dataset.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..utils import TinyOraacError

CAPTURED = 0.6          # share of the true mean − CVaR_0.1 gap the critic must have learned
CVAR_ERROR = 1 / 3      # largest |learned − true CVaR_0.1| as a share of that gap
NEEDED = 4              # datasets of six on which the choice and peer goals must hold
RISK_AVERSE, NEUTRAL = "O-RAAC_0.1", "O-D4PG"


def critics(sweep, datasets, row: str = RISK_AVERSE, which: str = "selected") -> dict:
    """``{dataset: [risky-state fidelity of each seed]}`` from ``sweep/dataset/row/seed*/fidelity_<which>.json``;
    a dataset whose runs have no fidelity file yet is left out. A file that cannot be read raises a
    TinyOraacError naming it and the command that remakes it."""
    out = {}
    for name in datasets:
        files = sorted(Path(sweep, name, row).glob(f"seed*/fidelity_{which}.json"))
        rows = []
        for f in files:
            try:
                fid = json.loads(f.read_text())
                rows.append({"seed": fid["seed"], "step": fid.get("step"), **fid["risky"]})
            except (OSError, ValueError, KeyError, TypeError) as e:
                raise TinyOraacError(f"{f} cannot be read as a fidelity check's file ({e!r}); make it again with "
                                     f"`python -m tinyoraac.fidelity {f.parent}`") from None
        if rows:
            out[name] = rows
    return out


def critic_goal(per_seed: list) -> dict:
    """The critic goal on one dataset: the seeds' mean captured share and CVaR_0.1 error share, the worst seed's.
    A seed whose risky states show no gap (the shares undefined: nothing to learn) is left out and not counted."""
    shown = [r for r in per_seed if r["captured"] is not None]
    if not shown:
        return {"seeds": 0, "met": False, "captured": None, "captured_worst": None, "cvar_error_share": None,
                "cvar_error_worst": None}
    captured = np.array([r["captured"] for r in shown], dtype=float)             # (seeds,)
    error = np.array([r["cvar_error_share"] for r in shown], dtype=float)        # (seeds,)
    return {"seeds": len(shown), "captured": float(captured.mean()), "captured_worst": float(captured.min()),
            "cvar_error_share": float(error.mean()), "cvar_error_worst": float(error.max()),
            "met": bool(captured.mean() >= CAPTURED and error.mean() <= CVAR_ERROR)}


def _risky_share(cell: dict) -> float:
    """The mean over seeds of the selected policies' share of risky steps (fresh episodes)."""
    return float(np.mean([s["risky_fraction"] for s in cell["per_seed"]]))


def choice_goal(cells: dict) -> dict:
    """The choice goal on one dataset, from ``table.collect``'s cells of the two rows (selected checkpoints)."""
    o, d = cells[RISK_AVERSE]["summary"], cells[NEUTRAL]["summary"]
    margin = o["cvar_0.1"]["mean"] - d["cvar_0.1"]["mean"]
    larger_std = max(o["cvar_0.1"]["std"], d["cvar_0.1"]["std"])
    risky = {RISK_AVERSE: _risky_share(cells[RISK_AVERSE]), NEUTRAL: _risky_share(cells[NEUTRAL])}
    out = {"cvar_margin": margin, "larger_std": larger_std, "cvar_above": bool(margin > larger_std),
           "mean_gap": d["mean"]["mean"] - o["mean"]["mean"], "mean_not_above": bool(d["mean"]["mean"] >= o["mean"]["mean"]),
           "risky_share": risky, "fewer_risky": bool(risky[RISK_AVERSE] < risky[NEUTRAL])}
    out["met"] = out["cvar_above"] and out["mean_not_above"] and out["fewer_risky"]
    return out


def peer_goal(cells: dict, peer: dict) -> dict:
    """The peer goal on one dataset: O-RAAC_0.1's mean CVaR_0.1 over seeds against one peer run's."""
    ours = cells[RISK_AVERSE]["summary"]["cvar_0.1"]["mean"]
    return {"peer": peer["algo"], "peer_cvar": float(peer["cvar_0.1"]), "peer_mean": float(peer["mean"]),
            "peer_steps": peer.get("steps"), "margin": ours - float(peer["cvar_0.1"]),
            "met": bool(ours >= float(peer["cvar_0.1"]))}


def load_peers(paths) -> dict:
    """``{dataset: peer run}`` from files of ``benchmarks/peer_d3rlpy.py``'s JSON line (or a list of them)."""
    out = {}
    for path in paths:
        text = Path(path).read_text().strip()
        runs = json.loads(text) if text.startswith("[") else [json.loads(line) for line in text.splitlines() if line]
        for run in runs:
            out[run["dataset"]] = run
    return out


def assess(table: dict, critic_rows: dict, peers: dict) -> dict:
    """Every goal on every dataset of ``table`` (a sweep's table.json) with both rows; counts against the targets."""
    per = {}
    for name, block in table["datasets"].items():
        cells = block["algorithms"]
        if RISK_AVERSE not in cells or NEUTRAL not in cells:
            continue
        per[name] = {"O-RAAC": cells[RISK_AVERSE]["summary"], "O-D4PG": cells[NEUTRAL]["summary"],
                     "critic": critic_goal(critic_rows[name]) if name in critic_rows else None,
                     "choice": choice_goal(cells),
                     "peer": peer_goal(cells, peers[name]) if name in peers else None}
    counts = {goal: sum(bool(p[goal] and p[goal]["met"]) for p in per.values()) for goal in ("critic", "choice", "peer")}
    checked = {goal: sum(p[goal] is not None for p in per.values()) for goal in ("critic", "choice", "peer")}
    return {"datasets": per, "met": counts, "checked": checked,
            "targets": {"critic": "every dataset", "choice": NEEDED, "peer": NEEDED}}


def _pct(x) -> str:
    return f"{100 * x:.0f} %"


def markdown(result: dict) -> str:
    """The goals as the docs show them: one table per goal, one row per dataset, and how many datasets meet each."""
    per, lines = result["datasets"], []
    lines += ["**Critic** (selected O-RAAC_0.1 critics at 24 risky dataset states, mean over seeds (worst seed); "
              f"goal: captured ≥ {_pct(CAPTURED)}, CVaR_0.1 error ≤ {_pct(CVAR_ERROR)} of the gap)", "",
              "| dataset | seeds | gap captured | CVaR_0.1 error / gap | met |", "|---|---|---|---|---|"]
    for name, p in per.items():
        c = p["critic"]
        lines.append(f"| {name} | – | not checked | – | – |" if c is None else
                     f"| {name} | 0 | no gap at these states | – | no |" if c["captured"] is None else
                     f"| {name} | {c['seeds']} | {_pct(c['captured'])} ({_pct(c['captured_worst'])}) | "
                     f"{_pct(c['cvar_error_share'])} ({_pct(c['cvar_error_worst'])}) | {'yes' if c['met'] else 'no'} |")
    lines += ["", "**Choice** (selected checkpoints, 100 fresh episodes, mean (std) over seeds; goal: CVaR_0.1 margin "
              f"> the larger std, O-D4PG's mean ≥ O-RAAC's, fewer risky steps; on ≥ {NEEDED} of 6)", "",
              "| dataset | O-RAAC_0.1 CVaR_0.1 / mean | O-D4PG CVaR_0.1 / mean | margin (larger std) | "
              "risky steps O-RAAC / O-D4PG | met |", "|---|---|---|---|---|---|"]
    for name, p in per.items():
        o, d, c = p["O-RAAC"], p["O-D4PG"], p["choice"]
        lines.append(f"| {name} | {o['cvar_0.1']['mean']:.0f} ({o['cvar_0.1']['std']:.0f}) / {o['mean']['mean']:.0f} | "
                     f"{d['cvar_0.1']['mean']:.0f} ({d['cvar_0.1']['std']:.0f}) / {d['mean']['mean']:.0f} | "
                     f"{c['cvar_margin']:+.0f} ({c['larger_std']:.0f}) | {_pct(c['risky_share'][RISK_AVERSE])} / "
                     f"{_pct(c['risky_share'][NEUTRAL])} | {'yes' if c['met'] else 'no'} |")
    lines += ["", f"**Peer** (d3rlpy, one seed, the same number of updates; goal: O-RAAC_0.1's CVaR_0.1 ≥ the peer's on "
              f"≥ {NEEDED} of 6)", "", "| dataset | peer CVaR_0.1 / mean | O-RAAC_0.1 CVaR_0.1 | margin | met |",
              "|---|---|---|---|---|"]
    for name, p in per.items():
        q = p["peer"]
        lines.append(f"| {name} | no peer run | – | – | – |" if q is None else
                     f"| {name} | {q['peer']} {q['peer_cvar']:.0f} / {q['peer_mean']:.0f} | "
                     f"{p['O-RAAC']['cvar_0.1']['mean']:.0f} | {q['margin']:+.0f} | {'yes' if q['met'] else 'no'} |")
    m, n = result["met"], result["checked"]
    lines += ["", f"Met: critic on {m['critic']} of {n['critic']} checked (goal: every dataset), choice on "
              f"{m['choice']} of {n['choice']} (goal: {NEEDED} of 6), peer on {m['peer']} of {n['peer']} "
              f"(goal: {NEEDED} of 6)."]
    return "\n".join(lines) + "\n"
