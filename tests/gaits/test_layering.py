"""gaits is generic: it imports numpy (matplotlib only to draw) and bondgraph's error hierarchy,
nothing of the compiler, the leg models, the reduction or the command line."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
STDLIB = {"__future__", "csv", "dataclasses", "importlib", "io", "math", "os", "pathlib",
          "tempfile", "typing"}


def test_gaits_imports_only_numpy_matplotlib_and_the_error_hierarchy():
    for path in sorted((ROOT / "gaits").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                assert top in STDLIB | {"numpy", "matplotlib"} or name == "bondgraph.errors", \
                    f"{path.name} imports {name}"


_RUN = """
import importlib.abc, sys
BLOCKED = {"codegen", "leg_models", "reduction", "bondleg", "numba", "sympy", "scipy",
           "networkx", "matplotlib"}

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"blocked: {name}")
        return None

sys.meta_path.insert(0, Block())
import gaits
assert "numpy" not in sys.modules  # nothing is imported before it is used
import numpy as np

def stride(X, P):
    return (P[:, :1] * X * (1 - X)), np.ones(X.shape[0]), np.zeros(X.shape[0], int)

fp = gaits.find_fixed_point(gaits.ReturnMap(stride, ("x",), [0.5], param_names=("r",),
                                            params=[2.5]))
print(repr((fp.status, float(fp.state[0]))))
"""


def test_gaits_runs_without_the_rest_of_the_project():
    proc = subprocess.run([sys.executable, "-c", _RUN], cwd=ROOT, capture_output=True, text=True,
                          timeout=300, env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    status, x = ast.literal_eval(proc.stdout.strip().splitlines()[-1])
    assert status == 0 and abs(x - 0.6) < 1e-8
