"""Compiling the integrators ahead of time: every entry point run once on a tiny model.

Split from :mod:`codegen.integrators` (which the compiled model imports), so that the
model is imported here and not there. A second process compiles parts of the integrators
meanwhile (:mod:`codegen.prebuild`), started before the tiny model is built.
"""

from __future__ import annotations

import time

import numpy as np
import sympy as sp

from bondgraph.system import DerivedSystem, StateInfo

from . import _cdrive, prebuild
from .integrators import _STATE, COMPILE_SECONDS, ENTRY_POINTS, is_cached, module, module_path
from .model import compile_model

__all__ = ["warmup"]


def warmup(entries=ENTRY_POINTS, log=None) -> dict:
    """Compile (or load) every entry point by running a 1-state model through it.

    Parameters
    ----------
    entries : iterable of str
    log : callable (str) -> None, optional
        Progress lines.

    Returns
    -------
    dict
        name -> seconds spent (compile or cache load).
    """
    entries = tuple(entries)
    times = {}
    # the second process starts first: it compiles while this one builds the tiny model
    with prebuild.parallel(entries, module(), module_path(), log=log):
        # the C driver of first runs (codegen._cdrive): built once, like the integrators
        t0 = time.perf_counter()
        if _cdrive.library(build=False) is None:
            built = _cdrive.library() is not None
            times["c_driver"] = time.perf_counter() - t0
            if log is not None and built:
                log(f"c_driver: built in {times['c_driver']:.1f} s")
        model = _tiny_model()
        runs = {
            "integrate": lambda: [model.simulate([1.0], [0.0, 0.1], outputs=True, method=m)
                                  for m in ("dopri5", "rosenbrock23", "radau5")],
            "integrate_batch": lambda: model.simulate_batch(np.ones((2, 1)), [0.0, 0.1],
                                                            outputs=True),
            "rhs_many": lambda: model.rhs(0.0, [1.0]),
            "outputs_many": lambda: model.outputs(0.0, [1.0]),
        }
        for name in entries:
            times[name] = _one(name, runs[name], log)
    return times


def _one(name, run, log) -> float:
    """Compile (or load) entry point `name` by calling `run`; the seconds it took."""
    cached = is_cached(name)
    if log is not None and not cached:
        log(f"{name}: compiling, about {COMPILE_SECONDS[name]} on 2 cores ...")
    t0 = time.perf_counter()
    _STATE["quiet"] = log is not None  # the log says it instead
    try:
        run()
    finally:
        _STATE["quiet"] = False
    took = time.perf_counter() - t0
    if log is not None:
        log(f"{name}: {'loaded from the cache' if cached else 'compiled'} in {took:.1f} s")
    return took


def _tiny_model():
    """A 1-state model ``x' = -k x + u`` with an output and an event, for :func:`warmup`."""
    x, k, u, t = sp.symbols("x k u t")
    system = DerivedSystem(
        name="warmup", states=(x,), state_info=(StateInfo("x", "flow", "warmup"),),
        rates=(sp.Symbol("x_dot"),), inputs=(u,), params=(k,), param_defaults={"k": 1.0},
        t=t, M=sp.Matrix([[1]]), F=sp.Matrix([-k * x + u]), outputs={"y": 2 * x})
    return compile_model(system, events={"half": {"expr": "x - 0.5", "terminal": False}})
