"""Imports run one way: no import cycle between modules, none upward between packages.

Every `import` in emosim/ and retarget/ counts, the ones inside functions too
(a lazy import is still a dependency, only a later one). The layers follow the
data flow, clip -> RNNPB -> clip -> retarget -> reference qpos -> physics ->
report / video / env, lowest first; a module may import from its own layer or a
lower one. Within a layer, packages may use each other as long as no cycle
forms (the package graph is checked for cycles too).
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("emosim", "retarget")

#: Lowest first. A name is a module or a package (covering everything under it);
#: a module belongs to the longest name that is a prefix of it.
#: Names that stand for a package's __init__ alone (its public face), not what is under it.
FACES: tuple[str, ...] = ("emosim",)
LAYERS: tuple[tuple[str, ...], ...] = (
    # foundation: errors, names, files, caches, maths; no project imports above it
    ("emosim.errors", "emosim.constants", "emosim.io", "emosim.cache", "emosim.progress", "emosim.geometry",
     "emosim.config_check", "emosim.gl_default", "emosim.contact", "emosim.limits", "emosim.npzfile", "emosim.jsonout",
     "emosim._version"),
    # clips in: readers, rigs, synthetic motion, datasets, clip metrics
    ("emosim.data",),
    # the body the motion is put on
    ("emosim.humanoid",),
    # 26-joint clip -> reference qpos of the humanoid
    ("retarget",),
    # the RNNPB and the physics
    ("emosim.model", "emosim.sim"),
    # scoring and pictures of a rollout
    ("emosim.evaluate", "emosim.render"),
    # products built on them
    ("emosim.envs", "emosim.mirror", "emosim.plots"),
    # experiment drivers, batches of them and the demo: they run the whole pipeline
    ("emosim.demo", "emosim.demo_contacts", "emosim.demo_motion", "emosim.model.case_studies", "emosim.model.bayes_studies",
     "emosim.model.contact_study", "emosim.batch"),
    # the command line and the package's public face
    ("emosim.cli", "emosim.__main__", "emosim"),
)


@dataclasses.dataclass(frozen=True)
class Import:
    """One import statement's edge: `source` (file:line) imports module `target` from module `importer`."""

    importer: str
    target: str
    file: str
    line: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.importer} -> {self.target}"


def find_modules(root: Path, packages: tuple[str, ...]) -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package __init__) for every .py file under the packages."""
    mods = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            mods[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return mods


def _type_checking_only(tree: ast.AST) -> set[int]:
    """ids of import nodes inside `if TYPE_CHECKING:` blocks (annotations only, never run)."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    return skip


def find_imports(root: Path, packages: tuple[str, ...]) -> list[Import]:
    """Every import (module level or inside a function) of one project module by another."""
    mods = find_modules(root, packages)

    def known(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    edges: dict[tuple[str, str, int], Import] = {}
    for mod, (path, is_pkg) in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        skip = _type_checking_only(tree)
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    package = ".".join(base + ([node.module] if node.module else []))
                else:
                    package = node.module or ""
                # `from pkg import sub` imports the submodule when there is one
                names = [f"{package}.{a.name}" if f"{package}.{a.name}" in mods else package for a in node.names]
            else:
                continue
            for name in names:
                target = known(name)
                if target is not None and target != mod:
                    edges.setdefault((mod, target, node.lineno),
                                     Import(mod, target, str(path.relative_to(root)), node.lineno))
    return list(edges.values())


def _layer_of(module: str, layers: tuple[tuple[str, ...], ...], faces: tuple[str, ...] = ()) -> tuple[int, str] | None:
    """(layer index, the declared name covering `module`) by the longest matching name, or None.

    A name in `faces` covers that module only, not the ones under it.
    """
    best = None
    for i, names in enumerate(layers):
        for name in names:
            covers = module == name or (name not in faces and module.startswith(name + "."))
            if covers and (best is None or len(name) > len(best[1])):
                best = (i, name)
    return best


def find_cycles(edges: list[tuple[str, str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan), each sorted."""
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in sorted(graph):  # iterative, so a deep graph cannot overflow the recursion limit
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def check_imports(root: Path, packages: tuple[str, ...], layers: tuple[tuple[str, ...], ...],
                  faces: tuple[str, ...] = ()) -> list[str]:
    """Every breach of the layering, one line each: unplaced modules, upward imports, module and package cycles."""
    mods = find_modules(root, packages)
    edges = find_imports(root, packages)

    def layer_of(module: str) -> tuple[int, str] | None:
        return _layer_of(module, layers, faces)

    problems = [f"{mods[m][0].relative_to(root)}: module {m} is in no layer; add it to LAYERS"
                for m in sorted(mods) if layer_of(m) is None]
    placed = [e for e in edges if layer_of(e.importer) and layer_of(e.target)]
    for e in placed:
        (lo, lo_name), (hi, hi_name) = layer_of(e.importer), layer_of(e.target)
        if hi > lo:
            problems.append(f"upward import {e} (layer {lo} {lo_name} imports layer {hi} {hi_name})")
    for comp in find_cycles([(e.importer, e.target) for e in edges]):
        inside = [str(e) for e in edges if e.importer in comp and e.target in comp]
        problems.append(f"import cycle between {', '.join(comp)}: " + "; ".join(inside))
    unit = {e: (layer_of(e.importer)[1], layer_of(e.target)[1]) for e in placed}
    for comp in find_cycles([u for u in unit.values() if u[0] != u[1]]):
        inside = [str(e) for e, (a, b) in unit.items() if a != b and a in comp and b in comp]
        problems.append(f"package cycle between {', '.join(comp)}: " + "; ".join(inside))
    return problems


def test_the_project_imports_run_one_way():
    problems = check_imports(ROOT, PACKAGES, LAYERS, FACES)
    assert not problems, "\n".join(problems)


def test_every_declared_layer_name_exists():
    mods = find_modules(ROOT, PACKAGES)
    missing = [name for names in LAYERS for name in names
               if name not in mods and not any(m.startswith(name + ".") for m in mods)]
    assert not missing, f"LAYERS names no module: {missing}"


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_checker_finds_a_lazy_cycle_and_an_upward_import(tmp_path):
    _write(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/low/__init__.py": "",
        "pkg/low/a.py": "from pkg.low import b\n",
        "pkg/low/b.py": "def f():\n    from . import a  # lazy, still a cycle\n",
        "pkg/low/c.py": "import os\n\n\ndef g():\n    from pkg.high.top import x\n",
        "pkg/high/__init__.py": "",
        "pkg/high/top.py": "from pkg.low.c import g\nx = 1\n",
    })
    layers = (("pkg.low",), ("pkg.high", "pkg"))
    problems = check_imports(tmp_path, ("pkg",), layers)
    assert any(p.startswith("upward import pkg/low/c.py:5: pkg.low.c -> pkg.high.top") for p in problems), problems
    assert any(p.startswith("import cycle between pkg.low.a, pkg.low.b") and "pkg/low/b.py:2" in p
               for p in problems), problems
    assert any(p.startswith("package cycle between pkg.high, pkg.low") for p in problems), problems


def test_the_checker_passes_a_clean_package_and_flags_an_unplaced_module(tmp_path):
    _write(tmp_path, {
        "pkg/__init__.py": "from pkg.high.top import x\n",
        "pkg/low.py": "import json\n",
        "pkg/high/__init__.py": "",
        "pkg/high/top.py": "from ..low import json\nfrom typing import TYPE_CHECKING\n"
                           "if TYPE_CHECKING:\n    from pkg import x\nx = 1\n",
    })
    assert check_imports(tmp_path, ("pkg",), (("pkg.low",), ("pkg.high",), ("pkg",))) == []
    problems = check_imports(tmp_path, ("pkg",), (("pkg.low",), ("pkg",)))
    assert problems == [], "pkg.high falls under pkg (the longest prefix), the same layer"
    problems = check_imports(tmp_path, ("pkg",), (("pkg.low",), ("pkg.high",)))
    assert problems == ["pkg/__init__.py: module pkg is in no layer; add it to LAYERS"], problems


@pytest.mark.parametrize("module, expected", [("emosim.data.synth.pose", "emosim.data"),
                                              ("emosim.model.case_studies", "emosim.model.case_studies"),
                                              ("emosim.model.rnnpb", "emosim.model"), ("emosim", "emosim"),
                                              ("emosim.unplaced", None)])
def test_a_module_belongs_to_its_longest_declared_name(module, expected):
    found = _layer_of(module, LAYERS, FACES)
    assert (found and found[1]) == expected
