"""The package's shape (docs/architecture.md): imports run down the layers only, with no circle; speed tricks and
process-wide settings stay at the edges; every file is read in one sitting (at most 400 lines).

    python tests/project/test_architecture.py        # prints the import graph, layer by layer
"""
import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2] / "tinyoraac"

# Every module of the package in its layer; an import may go to the same layer or below, never up.
LAYERS = {
    0: ["tinyoraac.utils", "tinyoraac.lib", "tinyoraac.lib.process", "tinyoraac.lib.fields", "tinyoraac.lib.cli",
        "tinyoraac.nn", "tinyoraac.metrics", "tinyoraac.lib.normal", "tinyoraac.lib.specs", "tinyoraac.lib.pickling",
        "tinyoraac.lib.fused", "tinyoraac.lib.chunked_adam",
        "tinyoraac.envs", "tinyoraac.envs.car", "tinyoraac.envs.mujoco", "tinyoraac.envs.ids"],        # base, toolkit
    2: ["tinyoraac.distortions", "tinyoraac.critic", "tinyoraac.vae", "tinyoraac.actor"],          # the paper
    3: ["tinyoraac.agent"],                                                                          # agent kit
    4: ["tinyoraac.oraac", "tinyoraac.baselines", "tinyoraac.baselines.wcpg", "tinyoraac.baselines.bear"],  # agents
    5: ["tinyoraac.training", "tinyoraac.training.skeleton", "tinyoraac.training.loop", "tinyoraac.training.checkpoint",
        "tinyoraac.training.online", "tinyoraac.training.replay", "tinyoraac.training.population",
        "tinyoraac.training.population_offline",
        "tinyoraac.training.evaluate",                                                  # loops (no agent: NOT_ON)
        "tinyoraac.data", "tinyoraac.data.policies", "tinyoraac.data.ars", "tinyoraac.data.ship",
        "tinyoraac.data.schema", "tinyoraac.data.tradeoff", "tinyoraac.data.stats", "tinyoraac.data.readers",
        "tinyoraac.data.generate", "tinyoraac.data.export", "tinyoraac.data.cli", "tinyoraac.data.__main__"],                 # datasets
    6: ["tinyoraac.plots", "tinyoraac.plots.common", "tinyoraac.plots.car", "tinyoraac.plots.offline",
        "tinyoraac.plots.fidelity"],
    7: ["tinyoraac.experiments", "tinyoraac.experiments.algorithms", "tinyoraac.experiments.offline",
        "tinyoraac.experiments.owcpg", "tinyoraac.experiments.table", "tinyoraac.experiments.budget",
        "tinyoraac.experiments.car", "tinyoraac.experiments.car_exact", "tinyoraac.experiments.cluster",
        "tinyoraac.experiments.results", "tinyoraac.experiments.fidelity", "tinyoraac.experiments.critic_first",
        "tinyoraac.experiments.goals",
        "tinyoraac.coursework"],
    8: ["tinyoraac.car", "tinyoraac.car_exact", "tinyoraac.offline", "tinyoraac.table", "tinyoraac.budget",
        "tinyoraac.owcpg", "tinyoraac.behavior", "tinyoraac.fidelity",
        "tinyoraac.goals"],                                                    # commands
    9: ["tinyoraac"],   # the package's face: the gymnasium ids (envs/ids.py)
}
# Layers below a layer that it may still not import. The loops (and datasets) sit above the agents but name none:
# they run any agent through the ``agent.Agent`` interface, and an experiment picks the agents (the car's table of
# algorithms is experiments/car.py's) and hands them over; the figures take plain data and name no agent either.
NOT_ON = {5: {4}, 6: {4}}
LAYER_NAMES = {9: "the package (import tinyoraac)", 0: "base and toolkit", 2: "learning core (the paper)", 3: "agent kit", 4: "agents",
               5: "loops and datasets", 6: "plots", 7: "experiments", 8: "commands"}


def modules() -> dict:
    """{module name: path} of every module of the package."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def layer_of(name: str) -> int:
    for layer, names in LAYERS.items():
        if name in names or name.startswith("tinyoraac.coursework.") and "tinyoraac.coursework" in names:
            return layer
    raise KeyError(f"{name} has no layer: add it to LAYERS in tests/project/test_architecture.py")


def imports(name: str, path: Path, mods: dict) -> set:
    """The package modules ``name`` imports anywhere in its file (functions too)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()

    def add(target: str) -> bool:
        if target in mods and target != name:
            found.add(target)
            return True
        return False
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:
                if not add(f"{base}.{a.name}"):
                    add(base)
        elif isinstance(node, ast.Import):
            for a in node.names:
                add(a.name)
    return found


def graph() -> dict:
    mods = modules()
    return {name: set(imports(name, path, mods)) for name, path in mods.items()}


def cycles(g: dict) -> list:
    """The strongly connected components with more than one module (Tarjan's algorithm)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)
    for v in g:
        if v not in index:
            visit(v)
    return out


def wrong_way(g: dict) -> list:
    """The imports of graph ``g`` that run up a layer, or down to a layer that ``NOT_ON`` keeps out of reach."""
    return [f"{a} (layer {layer_of(a)}) imports {b} (layer {layer_of(b)})" for a in g for b in g[a]
            if layer_of(b) > layer_of(a) or layer_of(b) in NOT_ON.get(layer_of(a), ())]


def test_every_module_has_a_layer_and_imports_run_down_only():
    up = wrong_way(graph())
    assert not up, "imports running back up, or from a loop or a figure to an agent:\n" + "\n".join(up)


def test_a_loop_that_named_an_agent_would_be_refused():
    """The loops name no agent (online.py once held the car's table of algorithms): the check would catch one."""
    g = graph()
    assert not any(b in LAYERS[4] for a in g if a.startswith("tinyoraac.training.") for b in g[a])
    g["tinyoraac.training.online"].add("tinyoraac.oraac")
    g["tinyoraac.training.population"].add("tinyoraac.baselines.wcpg")
    assert wrong_way(g) == ["tinyoraac.training.online (layer 5) imports tinyoraac.oraac (layer 4)",
                            "tinyoraac.training.population (layer 5) imports tinyoraac.baselines.wcpg (layer 4)"]


def test_folders_follow_the_layers():
    """Each folder of the package is one layer: lib/ and envs/ the base, baselines/ the agents, training/ the loops,
    data/ the datasets, plots/ the figures, experiments/ and coursework/ the experiments."""
    by_folder: dict = {}
    for name in modules():
        parts = name.split(".")
        if len(parts) > 1 and (ROOT / parts[1]).is_dir():
            by_folder.setdefault(parts[1], set()).add(layer_of(name))
    assert {folder: sorted(layers) for folder, layers in by_folder.items() if len(layers) > 1} == {}
    assert by_folder["training"] == {5} and by_folder["baselines"] == {4}


def test_no_import_circles():
    assert cycles(graph()) == []


# The names modules had before the package had folders (``wcpg`` is ``baselines.wcpg`` now): no alias keeps them
# working, so nothing may import them. benchmarks/fingerprints.py alone tries them, after the new paths, so that it
# runs on old code too.
OLD_NAMES = {"wcpg", "bear", "loop", "checkpoint", "online", "replay", "population", "evaluate", "plots_offline",
             "data_stats", "readers", "tradeoff", "data_cli", "policies_nn", "behavior_ship"}


def _old(module: str) -> bool:
    """Is ``module`` (``tinyoraac.wcpg``, ``tinyoraac.wcpg.x``) under an old name?"""
    parts = module.split(".")
    return len(parts) > 1 and parts[0] == "tinyoraac" and parts[1] in OLD_NAMES


def _user_sources():
    """(name, Python source) of the package, the tests, the benchmarks and the notebooks' code cells."""
    repo = ROOT.parent
    files = [*ROOT.rglob("*.py"), *(repo / "tests").rglob("*.py"), *(repo / "notebooks").glob("*.py"),
             *(p for p in (repo / "benchmarks").glob("*.py") if p.name != "fingerprints.py")]
    for p in sorted(files):
        yield str(p.relative_to(repo)), p.read_text()
    for p in sorted((repo / "notebooks").glob("*.ipynb")):
        cells = json.loads(p.read_text())["cells"]
        code = ["".join(line for line in c["source"] if not line.lstrip().startswith(("%", "!")))
                for c in cells if c["cell_type"] == "code"]
        yield str(p.relative_to(repo)), "\n".join(code)


def test_every_module_is_imported_by_its_own_name_and_without_a_star():
    """No alias table and no ``from ... import *``: a reader sees where every name comes from (the commands'
    files are command lines only; the experiments' functions are ``tinyoraac.experiments.car`` and so on)."""
    import tinyoraac
    assert not hasattr(tinyoraac, "MOVED")
    with pytest.raises(AttributeError):
        tinyoraac.wcpg
    bad = []
    for where, src in _user_sources():
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.ImportFrom):
                names = {a.name for a in node.names}
                if "*" in names:
                    bad.append(f"{where}:{node.lineno} imports * from {'.' * node.level}{node.module or ''}")
                if node.level == 0 and node.module == "tinyoraac" and names & OLD_NAMES:
                    bad.append(f"{where}:{node.lineno} imports {sorted(names & OLD_NAMES)} by an old name")
                if node.level == 0 and _old(node.module or ""):
                    bad.append(f"{where}:{node.lineno} imports from {node.module}, an old name")
            elif isinstance(node, ast.Import):
                bad += [f"{where}:{node.lineno} imports {a.name}, an old name" for a in node.names
                        if _old(a.name)]
    assert not bad, "\n".join(bad)


def test_the_learning_core_knows_nothing_of_populations_processes_or_commands():
    """One switch in nn.py (``STACKED``, set by population.update) is all the learning code knows of populations,
    besides each agent's word whether its update serves a stack (its config's ``trains_alone``); malloc and BLAS
    settings are the entry points' (lib/process.py)."""
    core = ["nn", "distortions", "critic", "vae", "actor", "oraac", "agent", "utils", "metrics",
            "baselines/wcpg", "baselines/bear", "training/loop"]
    banned = {"population", "Generators", "agent_mean", "mallopt", "ctypes", "process", "one_blas_thread",
              "keep_freed_memory"}
    for name in core:
        tree = ast.parse((ROOT / f"{name}.py").read_text())
        used = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} | \
               {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)} | \
               {a.name.rpartition(".")[2] for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))
                for a in n.names}
        assert not used & banned, (name, used & banned)
    stacked = [n for n in core if "STACKED" in (ROOT / f"{n}.py").read_text()]
    assert stacked == ["nn"]


def test_only_entry_points_make_process_wide_settings():
    allowed = {"tinyoraac.car", "tinyoraac.offline", "tinyoraac.table", "tinyoraac.owcpg", "tinyoraac.fidelity",
               "tinyoraac.experiments.car", "tinyoraac.experiments.table", "tinyoraac.experiments.cluster",
               "tinyoraac.lib.process"}
    callers = set()
    for name, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in ("start", "one_blas_thread", "keep_freed_memory") \
                    and isinstance(node.value, ast.Name) and node.value.id == "process":
                callers.add(name)
    assert callers <= allowed and {"tinyoraac.car", "tinyoraac.offline", "tinyoraac.table"} <= callers


@pytest.mark.parametrize("command", ["car", "offline", "table", "owcpg"])
def test_a_command_pins_blas_before_numpy_is_imported(command):
    code = (f"import os, runpy, sys\nseen = []\nclass Spy:\n    def find_spec(self, name, path=None, target=None):\n"
            f"        if name == 'numpy' and not seen:\n            seen.append(os.environ.get('OPENBLAS_NUM_THREADS'))\n"
            f"sys.meta_path.insert(0, Spy())\nsys.argv = ['{command}', '--help']\n"
            f"try:\n    runpy.run_module('tinyoraac.{command}', run_name='__main__')\nexcept SystemExit:\n    pass\n"
            f"print(seen)")
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                            "MKL_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.stdout.strip().splitlines()[-1] == "['1']", out.stderr


def test_importing_the_learning_code_changes_no_process_setting():
    code = "import os, tinyoraac.oraac, tinyoraac.experiments.car; print(os.environ.get('OPENBLAS_NUM_THREADS'))"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.stdout.split() == ["None"], out.stderr


MAX_LINES = 400   # a file a reader takes in at one sitting


def test_every_file_is_read_in_one_sitting():
    long = {str(p.relative_to(ROOT.parent)): n for p in ROOT.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, (
        f"over {MAX_LINES} lines: {long}. Split such a file by meaning, into modules that each say one thing, "
        "rather than squeezing lines together to fit")


def test_the_paper_components_are_at_the_top():
    for name in ("distortions", "critic", "vae", "actor", "oraac"):
        assert (ROOT / f"{name}.py").exists()


if __name__ == "__main__":
    g = graph()
    for layer in sorted(LAYERS, reverse=True):
        print(f"{layer} {LAYER_NAMES[layer]}")
        for name in LAYERS[layer]:
            if name in g:
                short = lambda m: m.replace("tinyoraac.", "") if m != "tinyoraac" else "tinyoraac"
                print(f"    {short(name):26s} -> {', '.join(sorted(short(m) for m in g[name])) or '-'}")
    print("circles:", cycles(g) or "none")
