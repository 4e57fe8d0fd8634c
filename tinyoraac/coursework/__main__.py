"""The command: ``list``, ``start NAME DIR [--force]``, ``grade NAME FILE [--fast] [--seed N] [--timeout S]``.

``grade``'s exit status: 0 every check ran and passed (a report left to the teacher is listed), 1 a check failed,
2 a usage error (unknown assignment, missing file), 3 nothing failed but not every check ran (``--fast``).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..utils import TinyOraacError
from . import grader, load, names, start
from .sandbox import TIMEOUT

EXIT = {"passed": 0, "failed": 1, "incomplete": 3}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m tinyoraac.coursework",
                                description="Coursework on the distortion β(u): list, start and grade assignments.")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="the assignments")
    s = sub.add_parser("start", help="copy an assignment's student file and instructions into a folder")
    s.add_argument("name", help="assignment (see list)")
    s.add_argument("folder", help="where to put the files (created if missing)")
    s.add_argument("--force", action="store_true", help="overwrite existing files with the fresh stub")
    g = sub.add_parser("grade", help="check a solution; exit status 1 if any check fails")
    g.add_argument("name", help="assignment (see list)")
    g.add_argument("solution", help="the student's file, e.g. hw1/cvar.py")
    g.add_argument("--fast", action="store_true",
                   help="skip the behaviour check (training, about 10 s per seed); the verdict then says so, exit 3")
    g.add_argument("--seed", type=int, default=None,
                   help="repeat a grading run: the seed its report printed (default: drawn fresh)")
    g.add_argument("--timeout", type=float, default=TIMEOUT,
                   help=f"seconds the student's process may take for the import and all calls (default {TIMEOUT:g})")
    a = p.parse_args(argv)
    try:
        if a.command == "list":
            for n in names():
                x = load(n)
                print(f"{n:<10} {x.title}  (student file {x.student_file})")
        elif a.command == "start":
            copied = start(a.name, a.folder, force=a.force)
            x = load(a.name)
            print("copied " + ", ".join(str(c) for c in copied))
            folder = Path(a.folder)
            print(f"next: read {folder / (a.name + '.md')}, edit {folder / x.student_file} under # YOUR CODE HERE, "
                  f"then\n  python -m tinyoraac.coursework grade {a.name} {folder / x.student_file}")
        else:
            graded = grader.grade(a.name, a.solution, fast=a.fast, seed=a.seed, timeout=a.timeout)
            print(grader.format_report(graded))
            return EXIT[grader.verdict(graded)]
    except TinyOraacError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
