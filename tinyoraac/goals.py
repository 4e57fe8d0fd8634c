"""``python -m tinyoraac.goals``: the critic, choice and peer goals, read from a finished Table 1 sweep.

    python -m tinyoraac.table --report-only --out runs/table                  # the sweep's table.json
    python -m tinyoraac.fidelity runs/table/*/O-RAAC_0.1/seed*                # each selected critic against rollouts
    python -m tinyoraac.goals --sweep runs/table --peers peers/iql_*.json     # the three goals, per dataset

Nothing is trained: the goals come from the sweep's ``table.json``, the ``fidelity_selected.json`` in each
O-RAAC_0.1 run folder and, optionally, peer runs of ``benchmarks/peer_d3rlpy.py`` (one JSON line per file).
Writes goals.md and goals.json into ``--out`` (default: the sweep folder). The goals are
``tinyoraac/experiments/goals.py``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from .experiments import goals
from .lib import cli
from .utils import atomic_write, write_json

PROG = "python -m tinyoraac.goals"


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description=__doc__.split("\n")[0])
    p.add_argument("--sweep", default="runs/table", metavar="DIR",
                   help="the sweep folder of python -m tinyoraac.table, with its table.json (default: runs/table)")
    p.add_argument("--peers", nargs="+", default=[], metavar="FILE",
                   help="peer runs: files holding benchmarks/peer_d3rlpy.py's JSON line (default: none)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="folder to write goals.md and goals.json into (default: the --sweep folder)")
    return p


def check(a: argparse.Namespace) -> tuple[dict, dict, dict, Path]:
    """The sweep's table, its critics' fidelity files and the peers, read before anything is written; a
    cli.UsageError naming the fix otherwise."""
    table_json = Path(a.sweep) / "table.json"
    if not table_json.is_file():
        raise cli.UsageError(f"--sweep {a.sweep}: no table.json there; make it with "
                             f"`python -m tinyoraac.table --report-only --out {a.sweep}`")
    try:
        table = json.loads(table_json.read_text())
        both = [goals.RISK_AVERSE in b["algorithms"] and goals.NEUTRAL in b["algorithms"]
                for b in table["datasets"].values()]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise cli.UsageError(f"{table_json} cannot be read as a sweep's table ({e!r}); make it again with "
                             f"`python -m tinyoraac.table --report-only --out {a.sweep}`") from None
    if not any(both):
        raise cli.UsageError(f"{table_json} has no dataset with both {goals.RISK_AVERSE} and {goals.NEUTRAL} rows; "
                             f"run the sweep with `--rows {goals.RISK_AVERSE} {goals.NEUTRAL}`")
    with cli.usage():
        critics = goals.critics(a.sweep, list(table["datasets"]))
    for f in a.peers:
        if not Path(f).is_file():
            raise cli.UsageError(f"--peers {f}: no such file (benchmarks/peer_d3rlpy.py prints a JSON line to save)")
    try:
        peers = goals.load_peers(a.peers)
    except (ValueError, KeyError) as e:
        raise cli.UsageError(f"--peers: a file is not peer_d3rlpy.py's JSON line ({e})") from None
    return table, critics, peers, cli.check_out(a.out if a.out is not None else a.sweep)


def _main(argv) -> int:
    a = parser().parse_args(argv)
    table, critics, peers, out = check(a)
    result = goals.assess(table, critics, peers)
    text = goals.markdown(result)
    print(text)
    atomic_write(out / "goals.md", lambda tmp: Path(tmp).write_text(text))
    write_json(out / "goals.json", result)
    print(f"wrote {out / 'goals.md'} and goals.json")
    return 0


def main(argv=None) -> int:
    return cli.command(_main, argv, prog=PROG)


if __name__ == "__main__":
    raise SystemExit(main())
