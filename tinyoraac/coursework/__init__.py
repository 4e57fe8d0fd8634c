"""Coursework: assignments in which the student writes the distortion β(u), and the grader that checks them.

    python -m tinyoraac.coursework list                       # the assignments
    python -m tinyoraac.coursework start cvar hw1/            # copy the student file and instructions
    python -m tinyoraac.coursework grade cvar hw1/cvar.py     # ✓/✗ per check; exit 0 only if all ran and passed

The contract a distortion meets is the docstring at the top of ``tinyoraac/distortions.py``. Each assignment is
a folder ``assignments/NAME/`` holding ``assignment.json`` (title, student file, functions, checks),
``instructions.md`` (copied out as ``NAME.md``), the student file(s) with a ``# YOUR CODE HERE`` stub, any other
file to copy (the design's report template and worked example), and ``reference.json`` (documented numbers,
written from ``formulas.py`` by ``_make_reference.py``; the grader does not read it). The grader
(``grader.py``) runs the student's file in a process of its own (``sandbox.py``, ``_child.py``) at parameter
values and u it draws for each run (``plan.py``) and judges the returned numbers itself (``contract.py``,
``formulas.py``, ``design.py``). Teacher notes: ``docs/coursework.md``.
"""
from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from ..utils import TinyOraacError

ASSIGNMENTS = Path(__file__).parent / "assignments"
NOT_COPIED = ("assignment.json", "reference.json", "instructions.md")


@dataclass
class Assignment:
    name: str
    folder: Path
    meta: dict               # assignment.json
    reference: dict | None   # reference.json, or None when the assignment has no unique answer

    @property
    def title(self) -> str:
        return self.meta["title"]

    @property
    def student_file(self) -> str:
        return self.meta["student_file"]


def names() -> list[str]:
    """The assignments shipped with the package, sorted."""
    return sorted(p.parent.name for p in ASSIGNMENTS.glob("*/assignment.json"))


def load(name: str) -> Assignment:
    """The assignment ``name``; raises :class:`TinyOraacError` listing the valid names."""
    folder = ASSIGNMENTS / name
    if not (folder / "assignment.json").is_file():
        raise TinyOraacError(f"unknown assignment {name!r}; choose one of {names()} "
                             f"(python -m tinyoraac.coursework list)")
    ref = folder / "reference.json"
    return Assignment(name, folder, json.loads((folder / "assignment.json").read_text(encoding="utf-8")),
                      json.loads(ref.read_text(encoding="utf-8")) if ref.is_file() else None)


def for_file(path: str | Path) -> Assignment:
    """The assignment whose student file has this file's name (``cvar.py`` -> ``cvar``)."""
    for name in names():
        if load(name).student_file == Path(path).name:
            return load(name)
    raise TinyOraacError(f"cannot tell the assignment of {path}: its name is none of "
                         f"{[load(n).student_file for n in names()]}; set TINYORAAC_ASSIGNMENT=NAME")


def files_to_copy(a: Assignment) -> dict[Path, str]:
    """Package file -> its name in the student's folder (``instructions.md`` becomes ``NAME.md``)."""
    out = {a.folder / "instructions.md": f"{a.name}.md"}
    for p in sorted(a.folder.iterdir()):
        if p.is_file() and p.name not in NOT_COPIED and not p.name.startswith("."):
            out[p] = p.name
    return out


def start(name: str, folder: str | Path, force: bool = False) -> list[Path]:
    """Copy assignment ``name`` into ``folder``; refuse to overwrite a student's file unless ``force``."""
    a = load(name)
    folder = Path(folder)
    targets = {src: folder / dst for src, dst in files_to_copy(a).items()}
    existing = [str(t) for t in targets.values() if t.exists()]
    if existing and not force:
        raise TinyOraacError(f"{', '.join(existing)} already exist(s); nothing was copied. Grade your work, "
                             f"or start in another folder, or add --force to overwrite it with the stub")
    folder.mkdir(parents=True, exist_ok=True)
    for src, dst in targets.items():
        shutil.copyfile(src, dst)
    return list(targets.values())
