"""Table 1 as the full sweep measured it, shipped with the package, so that a script or a student's own cell shows
it beside the paper's numbers without hours of sweeping; a sweep of one's own, when there is one, takes its place.

``sweep_summary.json`` (beside this file) is the ``table.json`` that the sweep command writes: per dataset and row,
every seed's selected and final metrics and their mean (std). It was made by

    python -m tinyoraac.table --rows O-RAAC_0.1 O-D4PG VAE Behavior O-WCPG BEAR                  # the sweep
    python -m tinyoraac.table --rows O-RAAC_0.1 O-D4PG VAE Behavior O-WCPG BEAR --report-only --no-figures --out runs/table
    cp runs/table/table.json tinyoraac/experiments/sweep_summary.json

at the default recipe (``--preset cpu``), 5 seeds, on 2026-12-24.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from . import table

SHIPPED = Path(__file__).with_name("sweep_summary.json")


def shipped() -> dict:
    """The shipped summary: ``{"command", "config", "datasets": {name: {"algorithms": {row: cell}}}}``."""
    return json.loads(SHIPPED.read_text())


def table1(datasets, sweep="runs/table", rows=None) -> tuple[dict, str]:
    """``({dataset: {row: cell}}, where it came from)`` for ``datasets``, cells as ``table.collect`` makes them:
    from the runs finished in ``sweep`` with today's settings if it holds any of these datasets' runs, else from
    the shipped summary. The description names ``sweep`` relative to the working directory (``shown``)."""
    jobs = table.make_jobs(datasets, rows or list(table.ROWS), table.SweepConfig.seeds, Path(sweep))
    own = table.collect(table.current(jobs))    # runs made with today's settings only
    if any(own.get(name) for name in datasets):
        return own, f"the runs finished in {shown(sweep)}"
    summary = shipped()
    cells = {name: {row: cell for row, cell in summary["datasets"][name]["algorithms"].items()
                    if rows is None or row in rows}
             for name in datasets if name in summary["datasets"]}
    return cells, f"the shipped summary of the full sweep ({SHIPPED.name}: {summary['command']})"


def shown(path) -> str:
    """``path`` relative to the working directory, as an output should show it: no machine's absolute path."""
    try:
        return os.path.relpath(path)
    except ValueError:   # on another drive (Windows): its last part
        return Path(path).name
