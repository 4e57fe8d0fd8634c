"""One command-line language for every ``python -m tinyoraac.X``: options made from a config dataclass, one
converter of values by a field's type, one check of output folders, one error wrapper.

- ``add_fields(parser, Config, ...)`` gives each field ``name`` an option ``--name`` (underscores as dashes)
  whose type comes from the field's annotation, whose help text and domain are the field's own (``lib/fields.py``:
  ``setting(default, help, at_least=...)``), and whose default is the field's. The parsed value is ``None`` unless the user gave the option, so
  ``given(args, Config)`` returns only what was typed (explicit options win over ``--quick``, say).
- ``settings(["batch_size=64"], Config)`` converts ``--set KEY=VALUE`` by the field's type and lists the valid
  keys when one is wrong; ``--set agent.batch_size=64`` is the same (the agent's config is a run's ``agent``).
- ``command(body)`` runs a command's ``body(argv)``: a :class:`UsageError` (a wrong invocation) exits 2, any
  other ``TinyOraacError`` or a ``DivergenceError`` (a runtime failure) exits 1, each as one line ``error: ...``;
  Ctrl-C exits 130 with where the work was saved; a reader leaving (``| head``) ends the output, not the work. No
  traceback for any of them; errors raised in worker processes arrive as the same exception (pickled), read the same.

The words, the same in every command: ``--seeds`` is a list of seeds; ``--out`` is where the command writes;
``--resume`` continues the work saved in ``--out`` and is an error when there is none; ``--cache DIR`` is the
cache folder (``$TINYORAAC_CACHE``; datasets in ``DIR/datasets``).
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import sys
import tempfile
import typing
from pathlib import Path

from ..utils import DivergenceError, TinyOraacError
from . import fields, process


class UsageError(TinyOraacError):
    """A wrong invocation: an unknown name, a value outside its domain, an output that cannot be written."""


class Parser(argparse.ArgumentParser):
    """argparse's parser: usage errors in one line, ``prog: error: ... (see prog --help)``, exit 2."""

    def __init__(self, *args, description: str | None = None, **kwargs):   # a docstring's line, shown without ``
        super().__init__(*args, description=description and description.replace("``", ""), **kwargs)

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# ---------------------------------------------------------------------------------------------------------------
# Options from a config dataclass
# ---------------------------------------------------------------------------------------------------------------
def field_type(cls, name: str):
    """``(kind, optional)`` of a field: kind is int, float, bool, str, tuple or dict (``object``: str)."""
    hint = typing.get_type_hints(cls)[name]
    args = typing.get_args(hint)
    optional = type(None) in args
    if optional:
        hint = next(a for a in args if a is not type(None))
    hint = typing.get_origin(hint) or hint
    return {object: str, list: tuple}.get(hint, hint), optional


def convert(text: str, kind, optional: bool = False, element=None):
    """``text`` as a value of ``kind``: ValueError naming what is allowed if it is not one."""
    if optional and text.strip().lower() in ("none", "null"):
        return None
    if kind is bool:
        low = text.strip().lower()
        if low in ("true", "1", "yes", "on"):
            return True
        if low in ("false", "0", "no", "off"):
            return False
        raise ValueError("true or false")
    if kind is int:
        try:
            return int(text)
        except ValueError:
            raise ValueError("a whole number") from None
    if kind is float:
        try:
            value = float(text)
        except ValueError:
            raise ValueError("a number") from None
        if not math.isfinite(value):
            raise ValueError("a finite number")
        return value
    if kind is tuple:
        items = json.loads(text) if text.strip().startswith("[") else [t for t in text.split(",") if t.strip()]
        return tuple(convert(str(x), element or str) for x in items)
    if kind is dict:
        value = json.loads(text)
        if not isinstance(value, dict):
            raise ValueError('a JSON object such as {"noise": 0.3}')
        return value
    return text


def _element(default, cls=None, name: str = ""):
    """The element type of a tuple field: its annotation's (``tuple[float, ...]``), else its default's (ints for
    ``(64, 64)``), else str."""
    if cls is not None:
        args = [a for a in typing.get_args(typing.get_type_hints(cls)[name]) if a is not Ellipsis]
        if args and isinstance(args[0], type):
            return args[0]
    return type(default[0]) if isinstance(default, tuple) and default else str


def add_fields(parser: argparse.ArgumentParser, cls, names=None, flags: dict | None = None,
               help: dict | None = None, positive=(), nonnegative=()) -> None:
    """An option per field of ``cls`` (``names``: those, in that order), its help line the field's (``lib/fields.py``).
    ``flags`` renames options (``{"env_steps": "--steps"}``), ``help`` replaces help texts; a field whose domain is
    ``at_least`` 0 or 1 (or that is named in ``positive`` or ``nonnegative``) refuses values below it as the
    command line is read. Every option's parsed value is ``None`` unless given (see :func:`given`)."""
    notes, by_name = fields.help_of(cls), {f.name: f for f in dataclasses.fields(cls)}
    for name in names or by_name:
        f = by_name[name]
        kind, optional = field_type(cls, name)
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        text = (help or {}).get(name) or notes.get(name) or name.replace("_", " ")
        text = text.replace("(None: ", "(default: ").replace("%", "%%")
        if default not in (None, "", ()) and "default: " not in text:    # a help line naming its default keeps it
            text += f" (default: {_show(default)})"
        flag = (flags or {}).get(name, "--" + name.replace("_", "-"))
        least = f.metadata.get("tinyoraac", {}).get("at_least")
        bound = 1 if name in positive else 0 if name in nonnegative else least if least in (0, 1) else None
        kw = dict(dest=name, default=None, help=text)
        if kind is bool:
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, **kw)
        elif kind is tuple:
            parser.add_argument(flag, nargs="+", type=typed(_element(default, cls, name), bound), metavar=name.upper(),
                                **kw)
        else:
            parser.add_argument(flag, type=typed(kind, bound, optional), metavar=_metavar(kind, name), **kw)


def _show(default) -> str:
    return " ".join(map(str, default)) if isinstance(default, tuple) else str(default)


def _metavar(kind, name: str) -> str:
    return {int: "N", float: "X"}.get(kind, name.upper())


def typed(kind, bound=None, optional=False):
    """An argparse ``type``: the value converted by ``kind`` and checked against ``bound`` (1: at least 1, 0: ≥ 0),
    for options that are not config fields (``add_fields`` uses it for those that are)."""
    def parse(text: str):
        try:
            value = convert(text, kind, optional)
        except (ValueError, json.JSONDecodeError) as e:
            raise argparse.ArgumentTypeError(f"{text!r} is not {e}") from None
        if bound is not None and value is not None and value < bound:
            raise argparse.ArgumentTypeError(f"{text} is not allowed: it must be {'at least 1' if bound else '≥ 0'}")
        return value
    parse.__name__ = kind.__name__
    return parse


def given(args: argparse.Namespace, cls, names=None) -> dict:
    """The fields of ``cls`` the user gave on the command line (tuples as tuples)."""
    names = names or [f.name for f in dataclasses.fields(cls)]
    return {n: getattr(args, n) if not isinstance(getattr(args, n), list) else tuple(getattr(args, n))
            for n in names if getattr(args, n, None) is not None}


def settings(items, cls, exclude=(), what: str | None = None) -> dict:
    """``--set KEY=VALUE`` items as ``{KEY: value}`` converted by the type of the field KEY of ``cls`` (a
    dataclass, or a tuple of them: the first that has KEY); a :class:`UsageError` lists the valid keys for an
    unknown one and names the type for a wrong value."""
    classes = cls if isinstance(cls, tuple) else (cls,)
    known = {}
    for c in reversed(classes):
        known.update({f.name: (c, f) for f in dataclasses.fields(c) if f.name not in exclude})
    what = what or " or ".join(f"a field of {c.__module__.replace('tinyoraac.', '')}.{c.__name__}" for c in classes)
    out = {}
    for item in items:
        key, eq, text = item.partition("=")
        if not eq:
            raise UsageError(f"--set {item!r}: write KEY=VALUE, KEY {what}: {', '.join(sorted(known))}")
        key = key.removeprefix("agent.")       # --set agent.gamma=0.9: the run's agent's field, as --set gamma=0.9
        if key not in known:
            raise UsageError(f"--set {key}=...: {key!r} is not {what}; valid keys: {', '.join(sorted(known))}")
        c, f = known[key]
        kind, optional = field_type(c, key)
        default = f.default if f.default is not dataclasses.MISSING else None
        try:
            out[key] = convert(text, kind, optional, element=_element(default, c, key))
        except (ValueError, json.JSONDecodeError) as e:
            raise UsageError(f"--set {key}={text}: {key} takes {e if str(e) else kind.__name__} "
                             f"(its default is {_show(default) if default is not None else 'None'})") from None
    return out


# ---------------------------------------------------------------------------------------------------------------
# Outputs, resumption, the cache
# ---------------------------------------------------------------------------------------------------------------
def check_out(path, flag: str = "--out") -> Path:
    """``path`` as an output folder that can be written, tried by writing: else a :class:`UsageError` naming it.
    The folder is made if missing (as the command would make it), and a probe file is written and removed."""
    path = Path(path).expanduser()
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path}: that is a file; {flag} names a folder to write into")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as e:
        raise UsageError(f"{flag} {path}: cannot write there ({e.strerror or e}); choose another {flag}") from None
    return path


def check_file_out(path, flag: str = "--out") -> Path:
    """``path`` as an output file, not a folder, whose folder can be written (``check_out`` of the folder)."""
    path = Path(path).expanduser()
    if path.is_dir():
        raise UsageError(f"{flag} {path}: that is a folder; {flag} names the file to write")
    check_out(path.parent if str(path.parent) else Path("."), flag)
    return path


@contextlib.contextmanager
def usage():
    """Within the block, a ``TinyOraacError`` is a wrong invocation: it leaves as a :class:`UsageError` (exit 2).
    For setting a command's work up from its arguments (configs check themselves when they are made)."""
    try:
        yield
    except UsageError:
        raise
    except TinyOraacError as e:
        raise UsageError(str(e)) from e


def nothing_to_resume(out, what: str = "run") -> UsageError:
    """The error of ``--resume`` on a folder that holds nothing to continue."""
    return UsageError(f"--resume: nothing to resume in {out} (no saved {what} there); run without --resume to "
                      f"start, or give the --out of the interrupted run")


def use_cache(folder) -> None:
    """``--cache DIR``: this process and the workers it starts use ``DIR`` as ``$TINYORAAC_CACHE``."""
    if folder is not None:
        os.environ["TINYORAAC_CACHE"] = str(check_out(folder, "--cache").resolve())


def add_cache(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cache", metavar="DIR", default=None,
                        help="the cache folder, as $TINYORAAC_CACHE, datasets in DIR/datasets (default: "
                             "$TINYORAAC_CACHE, else ~/.cache/tinyoraac)")


# ---------------------------------------------------------------------------------------------------------------
# The error wrapper of every entry point
# ---------------------------------------------------------------------------------------------------------------
def command(body, argv=None, prog: str = "tinyoraac") -> int:
    """Run ``body(argv)`` (a command's work, returning its exit status or None) with the shared error handling: exit
    2 for a :class:`UsageError` (and argparse's), 1 for another ``TinyOraacError`` or a ``DivergenceError``, 130 for
    Ctrl-C, one line ``prog: error: ...`` on stderr each; a reader leaving (``| head``) ends the output only."""
    try:
        with process.reader_may_leave():
            status = body(argv)
    except SystemExit as e:  # argparse's --help (0) and usage errors (2): returned, so main(argv) always returns
        if isinstance(e.code, str):
            print(e.code, file=sys.stderr)
            return 1
        return int(e.code or 0)
    except UsageError as e:
        return _fail(prog, e, 2)
    except (TinyOraacError, DivergenceError) as e:
        return _fail(prog, e, 1)
    except KeyboardInterrupt as e:  # TrainingInterrupted says where the run was saved
        print(f"\n{prog}: {str(e) or 'interrupted'}", file=sys.stderr)
        return 130
    return int(status or 0)


def _fail(prog: str, e: BaseException, status: int) -> int:
    print(f"{prog}: error: {' '.join(str(e).split())}", file=sys.stderr)
    return status


__all__ = ["UsageError", "Parser", "field_type", "convert", "add_fields", "given", "settings", "check_out",
           "typed", "check_file_out", "usage", "nothing_to_resume", "use_cache", "add_cache", "command"]
