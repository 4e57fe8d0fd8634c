"""Do the stored runs of a sweep still replay on today's code? The first steps of each, compared with its log.

    python benchmarks/replay_table.py runs/table                       # Table 1's runs (O-RAAC_0.1, O-D4PG, VAE)
    python benchmarks/replay_table.py runs/table --datasets hopper-medium --steps 250

For every finished run ``SWEEP/<dataset>/<row>/seed<k>`` of the rows trained by gradient steps, it trains the same
settings (``offline.saved_config``) for ``--steps`` steps (a multiple of the runs' log period, 250) and compares
the losses of the first log entry with those in the run's ``results.json``, bit for bit. The training numbers do
not depend on the budget or the evaluations (they draw from generators of their own), so a run made by today's
code replays exactly; one that does not was made by other code, and its cells in the table are stale. About 10 s
a run on one core. Prints one line per run and the count of those that differ; exit status 1 if any does.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from tinyoraac.lib import process

process.start()  # one BLAS thread, glibc keeps freed memory: as the commands do, before NumPy is imported

from tinyoraac.experiments import offline  # noqa: E402

ROWS = ("O-RAAC_0.1", "O-D4PG", "VAE")


def replay(folder: Path, steps: int) -> tuple[bool, dict, dict]:
    """(whether the first log entry replays exactly, today's entry, the stored one) of the run in ``folder``."""
    stored = json.loads((folder / "results.json").read_text())["log"][0]
    cfg = dataclasses.replace(offline.saved_config(folder), steps=steps, eval_every=steps, eval_episodes=1,
                              final_episodes=1)
    today = next(e for e in offline.run(cfg)["log"] if e["step"] == stored["step"])
    return all(today[k] == stored[k] for k in stored), today, stored


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path, help="the sweep folder (python -m tinyoraac.table's --out)")
    ap.add_argument("--datasets", nargs="*", help="only these datasets (default: every one in the sweep)")
    ap.add_argument("--rows", nargs="*", default=list(ROWS), help=f"rows to replay (default {' '.join(ROWS)})")
    ap.add_argument("--steps", type=int, default=250, help="steps to replay (default 250, the first log entry)")
    a = ap.parse_args(argv)
    names = a.datasets or sorted(p.name for p in a.sweep.iterdir() if p.is_dir() and p.name != "logs")
    differ = total = 0
    for name in names:
        for row in a.rows:
            for folder in sorted((a.sweep / name / row).glob("seed*")):
                if not (folder / "results.json").exists():
                    continue
                same, today, stored = replay(folder, a.steps)
                total, differ = total + 1, differ + (not same)
                print(f"{folder}: " + ("replays exactly" if same else f"DIFFERS at step {stored['step']}: today "
                      f"{today}, stored {stored}"), flush=True)
    print(f"{differ} of {total} runs differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
