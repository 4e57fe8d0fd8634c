"""The README, the docs and the stored notebook outputs read the same on any machine: they name no file outside
the repository, their links resolve, and a notebook's stored output holds no absolute path of the machine that
ran it and no progress-bar residue. Fast: nothing is executed (tests/end_to_end/test_notebooks.py runs the notebooks)."""
import json
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))

# an absolute path of a checkout, a home or a scratch folder: /work/..., /home/..., /root/..., /tmp/..., macOS's
# /Users/... and /private/var/..., Windows' C:\Users\...
MACHINE_PATH = re.compile(r"(?<![\w.~])(/work/|/home/|/root/|/tmp/|/Users/|/private/var/|/scratch/|[A-Z]:\\Users\\)")
PROGRESS = re.compile(r"\r(?!\n)|[█▏▎▍▌▋▊▉]|\|#+ *\||\d+%\|")   # a bare carriage return, block characters, tqdm bars
OUTSIDE = re.compile(r"\.\./shared|\$HOME/|\$\{HOME\}/|FINDINGS\.md|torch-bench-venv")
LINK = re.compile(r"\]\(([^)\s]+)\)")
HISTORY = re.compile(r"\bissues? #?\d+|#\d{2,}\b|\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,12}\b", re.I)  # an issue, a commit


def output_texts(nb: dict):
    """(cell index, text) of every stored output of a notebook: streams, results, displays, tracebacks."""
    for i, cell in enumerate(nb["cells"]):
        for out in cell.get("outputs", []):
            if "text" in out:
                yield i, "".join(out["text"])
            for mime, value in out.get("data", {}).items():
                if mime.startswith("text/") or mime == "application/json":
                    yield i, value if isinstance(value, str) else "".join(value) if isinstance(value, list) else json.dumps(value)
            if "traceback" in out:
                yield i, "\n".join(out["traceback"])


def slug(heading: str) -> str:
    """GitHub's anchor for a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_stored_notebook_outputs_hold_no_machine_path_or_progress_bar(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    bad = [(i, m.group(0), text[max(0, m.start() - 60):m.end() + 40])
           for i, text in output_texts(nb) for m in [*MACHINE_PATH.finditer(text), *PROGRESS.finditer(text)]]
    assert not bad, (f"{path.name}: stored outputs that depend on the machine that ran it (cell, match, context); "
                     f"print a relative path or a description, and strip progress bars: {bad[:5]}")


def test_the_checks_catch_what_they_are_for():
    paths = ["the runs finished in /work/main/runs/table", "runs in /tmp/tinyoraac_nb03_x", "/home/ann/x.npz",
             "/root/.cache/tinyoraac", "C:\\Users\\ann\\runs"]
    assert all(MACHINE_PATH.search(p) for p in paths)
    assert not any(MACHINE_PATH.search(p) for p in ["../runs/table", "runs/table", "~/.cache/tinyoraac/datasets",
                                                     "a temporary folder", "1.5 m/s"])
    bars = ["10%|█         | 1/10", "step 10\rstep 20", "[####      ] 40%|"]
    assert all(PROGRESS.search(b) for b in bars)
    assert not PROGRESS.search("line one\r\nline two\n| O-RAAC_0.1 | 5 | 417 (46) |")


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_readme_and_docs_name_no_file_outside_the_repository(path):
    text = path.read_text(encoding="utf-8")
    bad = [(text.count("\n", 0, m.start()) + 1, m.group(0)) for m in OUTSIDE.finditer(text)]
    assert not bad, f"{path.relative_to(ROOT)} names files outside the repository (line, text): {bad}"


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_readme_and_docs_cite_no_issue_numbers_or_commit_hashes(path):
    """They describe the code as it is; its history is in git."""
    text = re.sub(r"sha256[^\n]*", "", path.read_text(encoding="utf-8"))
    bad = [(text.count("\n", 0, m.start()) + 1, m.group(0)) for m in HISTORY.finditer(text)]
    assert not bad, f"{path.relative_to(ROOT)} cites issues or commits (line, text): {bad}"


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_readme_and_docs_links_resolve(path):
    text = path.read_text(encoding="utf-8")
    broken = []
    for m in LINK.finditer(text):
        target = m.group(1)
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.exists() or ROOT not in dest.parents:
            broken.append(target)
        elif anchor and dest.suffix == ".md":
            headings = re.findall(r"^#+ (.+)$", dest.read_text(encoding="utf-8"), flags=re.M)
            if anchor not in {slug(h) for h in headings}:
                broken.append(target)
    assert not broken, f"{path.relative_to(ROOT)}: links to nothing in the repository: {broken}"


def test_the_readme_is_read_in_five_minutes():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines; move detail into docs/"
    assert "## The one-minute path" in lines


def test_a_sweep_is_named_relative_to_the_working_directory(tmp_path, monkeypatch):
    """What a notebook prints of its sweep folder (results.table1's source): no absolute path."""
    from tinyoraac.experiments import results
    monkeypatch.chdir(tmp_path)
    assert results.shown(tmp_path / "runs" / "table") == os.path.join("runs", "table")
    (tmp_path / "notebooks").mkdir()
    monkeypatch.chdir(tmp_path / "notebooks")
    assert results.shown(tmp_path / "runs" / "table") == os.path.join("..", "runs", "table")
