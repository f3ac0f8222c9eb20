"""The example notebook runs (nbclient, an IPython kernel) and is committed executed.

Executed afresh, every code cell gives the outputs of the same kinds as the committed copy,
and the same printed text (numbers aside, which the last digits of a platform may change);
the committed copy has no volatile parts (execution times, kernel versions).
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BUILD = ROOT / "examples" / "build_notebook.py"


def _builder():
    spec = importlib.util.spec_from_file_location("build_notebook", BUILD)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _summary(nb):
    out = []
    for c in nb.cells:
        if c.cell_type != "code":
            continue
        kinds, text = [], ""
        for o in c.outputs:
            if o.output_type == "stream":
                # a stream's text may arrive in several chunks (timing; more under load):
                # consecutive chunks of one stream count as one output
                if not kinds or kinds[-1] != f"stream:{o.name}":
                    kinds.append(f"stream:{o.name}")
                text += o.text
            elif o.output_type == "error":
                kinds.append(f"error:{o.ename}")
            else:
                kinds.append(",".join(sorted(o.data)))
        out.append((c.source, kinds, re.sub(r"[-+]?\d[\d.]*(e[-+]?\d+)?", "#", text)))
    return out


def test_notebook_runs_and_matches_the_committed_copy(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    mod = _builder()
    committed = nbformat.read(mod.NOTEBOOK, as_version=4)
    fresh = mod.clean(mod.execute(mod.build(), tmp_path))
    assert _summary(fresh) == _summary(committed)
    assert not any(k.startswith("error") for _s, kinds, _t in _summary(fresh) for k in kinds)
    assert (tmp_path / "step.html").stat().st_size > 10_000
    assert (tmp_path / "step_frame.png").stat().st_size > 10_000
    # no volatile parts in the committed copy
    text = mod.NOTEBOOK.read_text()
    assert '"execution"' not in text and "iso_date" not in text and "Matplotlib v" not in text
    assert committed.metadata["language_info"] == {"name": "python"}
    assert all(c.get("execution_count") is not None for c in committed.cells
               if c.cell_type == "code")
