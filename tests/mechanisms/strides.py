"""Batched stride functions (the `gaits` interface) over a model's compiled hybrid phase.

``stride(X, P) -> (X_next, period, status)`` with `X` full states on the section and `P`
full parameter rows (the compiled model's order); one ``CompiledHybrid.strides`` call per
batch. Status 0 where the next crossing was reached, else the engine's status.
"""

from __future__ import annotations

import numpy as np

from codegen.status import Status


class HybridStride:
    """A picklable stride function of a compiled hybrid phase (see the module docstring)."""

    def __init__(self, hy, *, section=None, rtol=1e-12, atol=1e-12, t_max=None):
        self.hy, self.section, self.rtol, self.atol, self.t_max = hy, section, rtol, atol, t_max

    def __call__(self, X, P):
        s = self.hy.strides(np.atleast_2d(X), np.atleast_2d(P), n=1, section=self.section,
                            rtol=self.rtol, atol=self.atol, t_max=self.t_max)
        ok = s.status == Status.STRIDES
        status = np.where(ok, 0, np.where(s.status == 0, -99, s.status))
        return s.x, s.t, status.astype(np.int64)


class OutputFn:
    """``h(X, P) -> (B,)``: one output of the compiled model, row by row of `P`."""

    def __init__(self, cm, name):
        self.cm, self.k = cm, cm.output_names.index(name)

    def __call__(self, X, P):
        X, P = np.atleast_2d(X), np.atleast_2d(P)
        if P.shape[0] == 1:
            return self.cm.outputs(0.0, X, P[0])[:, self.k]
        return np.array([self.cm.outputs(0.0, x, p)[self.k] for x, p in zip(X, P)])


def map_for(model, section: str, *, hold: bool = True, params=None, x_ref=None, **kw):
    """A :class:`gaits.ReturnMap` of `model` on its declared section `section`."""
    from gaits import Hold, ReturnMap

    sec = model.spec.sections[section]
    cm = model.compiled()
    hy = model.hybrid(sec.phase)
    values = model.values(sec.phase, overrides=params or {})
    p = cm.params(**values)
    if x_ref is None:
        x_ref = model.initial_state(sec.phase, values=values)
    holds = [Hold(out, OutputFn(cm, out), st, value=0.0) for out, st in sec.relation.items()]
    if hold:
        holds += [Hold(out, OutputFn(cm, out), st) for out, st in sec.holds.items()]
    conserved = {} if hold else {c: OutputFn(cm, c) for c in sec.conserved}
    args = dict(section=dict(sec.fixed), ignore=sec.ignore, hold=tuple(holds),
                conserved=conserved, param_names=cm.param_names, params=p, stride_tol=1e-12)
    args.update(kw)
    return ReturnMap(HybridStride(hy, section=sec.event), cm.state_names, x_ref, **args)
