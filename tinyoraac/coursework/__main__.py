"""The command: ``list``, ``start NAME FOLDER [--force]``, ``grade NAME FILE [--fast] [--seed N] [--timeout S]``.

``grade``'s exit status: 0 every check ran and passed (a report left to the teacher is listed), 1 a check failed,
2 a usage error (unknown assignment, missing file, a seed below 0, a time limit not above 0, a folder that is a
file or cannot be written, files that would be overwritten), 3 nothing failed but not every check ran
(``--fast``). Every usage error is one line, given before anything is copied or run.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..lib import cli
from . import grader, load, names, start
from .sandbox import TIMEOUT

EXIT = {"passed": 0, "failed": 1, "incomplete": 3}
PROG = "python -m tinyoraac.coursework"


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG,
                   description="Coursework on the distortion β(u): list, start and grade assignments.")
    sub = p.add_subparsers(dest="command", required=True, metavar="{list,start,grade}", help="what to do")
    sub.add_parser("list", help="the assignments")
    s = sub.add_parser("start", help="copy an assignment's student file and instructions into a folder")
    s.add_argument("name", help="assignment (see list)")
    s.add_argument("folder", metavar="FOLDER", help="where to put the files (created if missing)")
    s.add_argument("--force", action="store_true", help="overwrite existing files with the fresh stub")
    g = sub.add_parser("grade", help="check a solution; exit status 1 if any check fails")
    g.add_argument("name", help="assignment (see list)")
    g.add_argument("solution", metavar="SOLUTION", help="the student's file, e.g. hw1/cvar.py")
    g.add_argument("--fast", action="store_true",
                   help="skip the behaviour check (training, about 10 s per seed); the verdict then says so, exit 3")
    g.add_argument("--seed", type=cli.typed(int, bound=0), default=None,
                   help="repeat a grading run: the seed its report printed (≥ 0; default: drawn fresh)")
    g.add_argument("--timeout", type=float, default=TIMEOUT,
                   help=f"seconds the student's process may take for the import and all calls (default: {TIMEOUT:g})")
    return p


def main(argv=None) -> int:
    """``python -m tinyoraac.coursework``: the exit status (2 a wrong invocation, 1 a failure during the work)."""
    return cli.command(_main, argv, prog=PROG)


def _main(argv) -> int:
    """Parse and check the whole invocation (a :class:`cli.UsageError` for a wrong one), then do the work."""
    a = parser().parse_args(argv)
    if a.command == "list":
        for n in names():
            x = load(n)
            print(f"{n:<10} {x.title}  (student file {x.student_file})")
        return 0
    _assignment(a.name)
    if a.command == "start":
        folder = cli.check_out(a.folder, "FOLDER")
        with cli.usage():   # files that exist: nothing is copied, a usage error
            copied = start(a.name, folder, force=a.force)
        x = load(a.name)
        print("copied " + ", ".join(str(c) for c in copied))
        print(f"next: read {folder / (a.name + '.md')}, edit {folder / x.student_file} under # YOUR CODE HERE, "
              f"then\n  python -m tinyoraac.coursework grade {a.name} {folder / x.student_file}")
        return 0
    if not (math.isfinite(a.timeout) and a.timeout > 0):
        raise cli.UsageError(f"--timeout {a.timeout:g}: the time limit must be positive (seconds), "
                             f"the default is {TIMEOUT:g}")
    solution = Path(a.solution)
    if solution.is_dir():
        raise cli.UsageError(f"SOLUTION {solution}: that is a folder; give the student's file, e.g. "
                             f"{solution / load(a.name).student_file}")
    if not solution.is_file():
        raise cli.UsageError(f"solution file {solution} not found")
    with cli.usage():   # the grader's own refusals (a path it cannot grade) are the user's; a failed check is 1
        graded = grader.grade(a.name, a.solution, fast=a.fast, seed=a.seed, timeout=a.timeout)
    print(grader.format_report(graded))
    return EXIT[grader.verdict(graded)]   # 1: a check failed


def _assignment(name: str) -> None:
    """A UsageError listing the assignments when ``name`` is none of them."""
    if name not in names():
        raise cli.UsageError(f"unknown assignment {name!r}; choose one of {', '.join(names())} "
                             f"(python -m tinyoraac.coursework list)")


if __name__ == "__main__":
    sys.exit(main())
