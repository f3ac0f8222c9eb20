"""The layout of the packages: an import graph without circles, layers that import only
downwards, no private name reached across packages, no leg in the generic layers, modules
of at most 800 lines in the packages this layout covers.

Read from the sources with :mod:`ast` (nothing is imported): every ``import`` and ``from
... import`` counts, at the top of a module or inside a function.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bondgraph", "codegen", "sweep", "mechanisms", "reduction", "leg_models", "gaits",
            "bondleg")
#: what each package may import of the project (one-way layers, bondgraph at the bottom)
ALLOWED = {
    "bondgraph": set(),
    "codegen": {"bondgraph"},
    "sweep": {"bondgraph", "codegen"},
    "reduction": {"bondgraph", "codegen", "sweep"},
    "mechanisms": {"bondgraph", "codegen"},
    "leg_models": {"bondgraph", "codegen", "mechanisms"},
    "gaits": {"bondgraph", "codegen", "sweep"},
    "bondleg": {"bondgraph", "codegen", "sweep", "mechanisms", "reduction", "leg_models", "gaits"},
}


def _modules():
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            rel = f.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            yield ".".join(parts), f


MODULES = dict(_modules())


def _imports(name: str, path: Path):
    """``(imported module, imported names, line)`` of every import in the module."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, (), node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                up = base[:len(base) - node.level + 1]
                mod = ".".join(up + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            names = tuple(a.name for a in node.names)
            yield mod, names, node.lineno
            for n in names:  # `from pkg import module` imports that module
                if f"{mod}.{n}" in MODULES:
                    yield f"{mod}.{n}", (), node.lineno


def _graph():
    g = nx.DiGraph()
    for name, path in MODULES.items():
        g.add_node(name)
        for mod, _, _ in _imports(name, path):
            target = mod
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target and target != name and not name.startswith(target + "."):
                g.add_edge(name, target)
    return g


def test_no_import_cycles():
    cycles = list(nx.simple_cycles(_graph()))
    assert not cycles, "import circles:\n" + "\n".join(" -> ".join(c + [c[0]]) for c in cycles)


def test_layers_import_only_downwards():
    bad = []
    for name, path in MODULES.items():
        pkg = name.split(".")[0]
        for mod, _, line in _imports(name, path):
            top = mod.split(".")[0]
            if top in PACKAGES and top != pkg and top not in ALLOWED[pkg]:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


def test_no_private_name_across_packages():
    bad = []
    for name, path in MODULES.items():
        pkg = name.split(".")[0]
        for mod, names, line in _imports(name, path):
            top = mod.split(".")[0]
            if top not in PACKAGES or top == pkg:
                continue
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            private += [p for p in mod.split(".")[1:] if p.startswith("_")]
            if private:
                bad.append(f"{path.relative_to(ROOT)}:{line} takes {private} from {mod}")
    assert not bad, "\n".join(bad)


#: names of the paper's leg, its parts and its cases; none belongs in the generic layers
LEG_WORDS = ("thigh", "tibia", "tendon", "linkage", "case1", "case2", "case3", "mrobot",
             "knee", "hip", "liftoff", "touchdown", "k_ground", "J_hip", "u_scale")


def _code_words(path: Path):
    """``(line, text)`` of the identifiers and string constants of a module's code: its
    docstrings and comments (which may cite a model as an example) left out."""
    tree = ast.parse(path.read_text(), str(path))
    docs = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            docs.add(id(body[0].value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            yield node.lineno, node.id
        elif isinstance(node, ast.Attribute):
            yield node.lineno, node.attr
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.arg)):
            yield node.lineno, getattr(node, "name", None) or node.arg
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and id(node) not in docs:
            yield node.lineno, node.value


#: the words of legged locomotion that the model-file format itself uses: a unilateral
#: contact's events are ``<name>_touchdown`` and ``<name>_liftoff`` whatever the model
FORMAT_WORDS = {"mechanisms": ("touchdown", "liftoff")}


@pytest.mark.parametrize("pkg", ["bondgraph", "codegen", "sweep", "mechanisms"])
def test_no_leg_names_in_generic_layers(pkg):
    """No name of the paper's leg in the code of the generic layers: they take what a model
    declares (its parameter-set names, phases, options, bounds), whichever model it is."""
    words = [w for w in LEG_WORDS if w not in FORMAT_WORDS.get(pkg, ())]
    pattern = re.compile(r"(?<![a-z])(" + "|".join(words) + r")(?![a-z])", re.IGNORECASE)
    hits = []
    for f in sorted((ROOT / pkg).rglob("*.py")):
        for line, text in _code_words(f):
            m = pattern.search(text)
            if m:
                hits.append(f"{f.relative_to(ROOT)}:{line}: {m.group(0)!r} in {text.strip()[:90]!r}")
    assert not hits, "\n".join(hits)


def test_leg_names_are_found():
    """The search finds a leg name where there is one (a check of the test itself)."""
    words = [t for _, t in _code_words(ROOT / "leg_models" / "linkage_leg.py")]
    assert any(re.search(r"(?<![a-z])thigh(?![a-z])", w, re.IGNORECASE) for w in words)


#: every Python file of the repository keeps to 800 lines (the packages, tests and benchmarks),
#: and so does the C that the exports ship
SIZED_TREES = (*PACKAGES, "tests", "benchmarks")


def test_modules_at_most_800_lines():
    files = [f for tree in SIZED_TREES for f in sorted((ROOT / tree).rglob("*.py"))]
    files += sorted((ROOT / "codegen" / "csrc").glob("*.[ch]"))  # the C the exports ship
    assert len(files) > len(MODULES)  # the tests and benchmarks were read too
    big = [f"{f.relative_to(ROOT)}: {n} lines" for f in files
           if (n := len(f.read_text().splitlines())) > 800]
    assert not big, "\n".join(big)


#: test folders that serve every package rather than mirror one
CROSS_CUTTING = {"reference", "docs", "property", "__pycache__"}


def _subpackages(pkg: Path) -> set[str]:
    return {d.name for d in pkg.iterdir() if d.is_dir() and (d / "__init__.py").exists()}


def test_tests_mirror_the_package_layout():
    """tests/<package>/ for each package (and tests/<package>/<subpackage>/ below it), so a
    module's tests are found where the module is; only the shared folders stand apart."""
    stray = []
    for d in sorted(p for p in (ROOT / "tests").iterdir() if p.is_dir()):
        if d.name in CROSS_CUTTING:
            continue
        if d.name not in (*PACKAGES, "benchmarks"):
            stray.append(f"tests/{d.name}/ mirrors no package")
            continue
        subs = _subpackages(ROOT / d.name)
        for s in sorted(p for p in d.iterdir() if p.is_dir() and p.name != "__pycache__"):
            if s.name not in subs:
                stray.append(f"tests/{d.name}/{s.name}/ mirrors no subpackage of {d.name}")
    assert not stray, "\n".join(stray)
    for pkg in PACKAGES:  # every package has its tests
        assert list((ROOT / "tests" / pkg).glob("test_*.py")) or list(
            (ROOT / "tests" / pkg).rglob("test_*.py")), f"tests/{pkg}/ has no tests"


def test_the_graph_sees_known_edges():
    """The reader finds imports of every form (a check of the test itself)."""
    g = _graph()
    assert g.has_edge("bondleg.sweep", "sweep.engine")  # from sweep.engine import ...
    assert g.has_edge("reduction.psweep", "sweep.metrics")
    assert g.has_edge("codegen.model", "codegen.batch")  # from .batch import ...
    assert g.has_edge("bondleg.runtime", "bondleg.models")
