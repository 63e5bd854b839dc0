"""The project's import graph (every import statement, at module level, in a function or under
TYPE_CHECKING, read with the ast module): no circle, no process package importing another or
the batch engine, the reproduction or the CLI, no shared module importing a process package,
and the models below the code that uses them."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = "scc"
PROCESSES = ("cc", "uav_sim", "link_emulator", "ue_sim")
TOP_ONLY = ("scc.engine", "scc.reproduce", "scc.cli")    # what no process package may import


# Layers of scc's model code (the modules of scc/, scc/models/ and scc/schemes/), bottom first
# (the paper's models alone at the bottom, with the atomic file writer their cache uses): a module
# imports only from its own layer or below (within a layer, the graph has no circle).
LAYERS = (
    ("scc", "scc.atomic", "scc.schema", "scc.scenario_file", "scc.models", "scc.models.geometry", "scc.models.channel",
     "scc.models.blocklength", "scc.models.dynamics", "scc.models.sensing", "scc.models.stability",
     "scc.models.positioning", "scc.models.scheduling", "scc.models.burst",
     "scc.models.link_split"),
    ("scc.streams", "scc.metrics", "scc.schemes", "scc.scheme_registry", "scc.events",
     "scc.expectations"),
    ("scc.config",),
    ("scc.world",),
    ("scc.records", "scc.tally", "scc.trace", "scc.link_faults"),
    ("scc.schemes.allocation", "scc.schemes.proposed", "scc.schemes.continuous",
     "scc.schemes.periodic", "scc.schemes.none", "scc.schemes.optimized", "scc.schemes.split",
     "scc.schemes.limit",
     "scc.schemes.dispatch", "scc.schemes.params"),
    ("scc.slot",),
    ("scc.cc_core",),
    ("scc.engine",),
)
# scc's own modules above every layer (with scc's sub-packages other than scc.schemes: the SIL
# plumbing, the reproduction): a model module never imports them.
ABOVE_THE_MODELS = ("scc.cli", "scc.warmup", "scc.node", "scc.check", "scc.testing",
                    "scc.run_figure")


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Every module of the five packages, by dotted name (a package by its own name)."""
    out = {}
    for pkg in (SHARED, *PROCESSES):
        for path in (root / pkg).rglob("*.py"):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _known(name: str, mods: dict[str, Path]) -> str | None:
    """The project module `name` is, or is inside (``scc.config.Scenario`` -> ``scc.config``)."""
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """The project modules `module` imports anywhere in its source."""
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    deps: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            deps.update(filter(None, (_known(a.name, mods) for a in node.names)))
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package[:len(package) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for alias in node.names:
                full = f"{base}.{alias.name}"
                dep = full if full in mods else _known(base, mods)
                if dep:
                    deps.add(dep)
    deps.discard(module)
    return deps


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    mods = modules(root)
    return {m: imports_of(m, p, mods) for m, p in mods.items()}


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[set[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[v] = min(low[v], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(comp)
    return found


def _top(module: str) -> str:
    return module.split(".")[0]


def _inside(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_the_graph_reader_sees_every_kind_of_import(tmp_path):
    """Relative, absolute, from-package, function-level and TYPE_CHECKING imports all count,
    and a circle through a function-level import is found."""
    (tmp_path / "scc" / "sub").mkdir(parents=True)
    for pkg in PROCESSES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "scc" / "__init__.py").write_text("")
    (tmp_path / "scc" / "sub" / "__init__.py").write_text("from .leaf import f\n")
    (tmp_path / "scc" / "sub" / "leaf.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..b import B\n")
    (tmp_path / "scc" / "a.py").write_text("from . import sub\nimport scc.b\n")
    (tmp_path / "scc" / "b.py").write_text("def g():\n    from .a import x\n")
    (tmp_path / "cc" / "m.py").write_text("from scc.sub.leaf import f\nimport uav_sim\n")
    g = import_graph(tmp_path)
    assert g["scc.a"] == {"scc.sub", "scc.b"}
    assert g["scc.sub"] == {"scc.sub.leaf"}
    assert g["scc.sub.leaf"] == {"scc.b"}
    assert g["scc.b"] == {"scc.a"}
    assert g["cc.m"] == {"scc.sub.leaf", "uav_sim"}
    assert cycles(g) == [{"scc.a", "scc.b", "scc.sub", "scc.sub.leaf"}]


def test_no_import_circle(graph):
    found = cycles(graph)
    assert not found, f"import circles: {[sorted(c) for c in found]}"


def test_process_packages_import_only_the_shared_package(graph):
    bad = sorted((m, d) for m, deps in graph.items() if _top(m) in PROCESSES for d in deps
                 if _top(d) in PROCESSES and _top(d) != _top(m))
    assert not bad, f"a process package imports another: {bad}"


def test_process_packages_never_import_the_engine_reproduction_or_cli(graph):
    bad = sorted((m, d) for m, deps in graph.items() if _top(m) in PROCESSES for d in deps
                 if any(_inside(d, t) for t in TOP_ONLY))
    assert not bad, f"a process package imports the batch engine, reproduction or CLI: {bad}"


def test_the_shared_package_never_imports_a_process_package(graph):
    bad = sorted((m, d) for m, deps in graph.items() if _top(m) == SHARED for d in deps
                 if _top(d) in PROCESSES)
    assert not bad, f"scc imports a process package: {bad}"


def test_models_never_import_upward(graph):
    layer = {m: i for i, names in enumerate(LAYERS) for m in names}
    layered = [m for m in graph if m in layer]
    folders = (ROOT / SHARED, ROOT / SHARED / "models", ROOT / SHARED / "schemes")
    missing = sorted(m for m, path in modules().items() if path.parent in folders
                     and m not in layer and m not in ABOVE_THE_MODELS)
    assert not missing, f"scc modules without a layer (add them to LAYERS): {missing}"
    upward = sorted((m, d) for m in layered for d in graph[m]
                    if _top(d) == SHARED and layer.get(d, len(LAYERS)) > layer[m])
    assert not upward, f"imports running upward: {upward}"


def test_the_config_reads_the_scheme_registry_without_loading_the_kernels():
    """Validating a scenario (its scheme name and options) loads neither numba nor a scheme."""
    import subprocess
    import sys
    code = ("import sys; from scc.config import load_scenario; "
            "sc = load_scenario('configs/paper.yaml', ['scheme.name=optimized', "
            "'scheme.options={defer_cost_ratio: 2.0}']); "
            "print(sc.scheme.options, sorted(m for m in sys.modules "
            "if m in ('numba', 'scc.schemes') or m.startswith(('scc.schemes.', 'scc.records', 'scc.world'))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "{'defer_cost_ratio': 2.0} []"


def test_the_compiled_code_cache_is_keyed_by_every_package_that_holds_kernels(tmp_path):
    """numba checks only the timestamp of the file a compiled function is defined in, so the
    cache directory is keyed by a hash of scc's kernel sources: a change in any file of scc/,
    scc/models/ or scc/schemes/ (where the inlined helpers live) must give another directory."""
    import importlib.util
    import shutil

    tree = tmp_path / "scc"
    shutil.copytree(ROOT / "scc", tree, ignore=shutil.ignore_patterns("__pycache__"))
    spec = importlib.util.spec_from_file_location("scc_copy", tree / "__init__.py")

    def key() -> str:
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod._numba_cache_dir()

    base = key()
    for rel in ("slot.py", "models/dynamics.py", "schemes/proposed.py"):
        path = tree / rel
        original = path.read_text()
        path.write_text(original + "\n# edited\n")
        assert key() != base, f"an edit of scc/{rel} keeps the compiled-code cache"
        path.write_text(original)
    assert key() == base
