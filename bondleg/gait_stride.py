"""The callables of a gait's return map: the batched stride, section outputs, linear forms.

Module-level classes that pickle with their compiled model, so that stability maps run on
worker processes (:mod:`bondleg.gait` builds the map from them).
"""

from __future__ import annotations

import numpy as np

__all__ = ["DEFAULT_RTOL", "DEFAULT_ATOL", "HybridStride", "SectionOutput", "LinearForm"]

_STRIDES = 2  # codegen.status.Status.STRIDES: the n-th crossing was reached
_INCOMPLETE = -15  # Status.STRIDES_INCOMPLETE

#: Default tolerances of a gait's strides: fixed points and multipliers come from finite
#: differences of whole strides, which need them tight.
DEFAULT_RTOL, DEFAULT_ATOL = 1e-10, 1e-12

class HybridStride:
    """The batched stride ``(X, P) -> (X_next, period, status)`` of a compiled hybrid phase.

    From states on the section to the ``n``-th next crossing; status 0 where it was reached,
    else the run's status (:mod:`codegen.status`), whose message :meth:`message` gives.
    Pickles with its :class:`~codegen.hybrid.CompiledHybrid` (for worker processes).
    """

    def __init__(self, hybrid, section: str, *, n: int = 1, t_max: float | None = None,
                 rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                 method: str = "dopri5", max_steps: int = 1_000_000):
        self.hybrid = hybrid
        self.section = section
        self.n = int(n)
        self.t_max = float(hybrid.hybrid.t_max if t_max is None else t_max)
        self.rtol, self.atol = float(rtol), float(atol)
        self.method = method
        self.max_steps = int(max_steps)
        self.messages: dict = {}
        self._prepared: dict = {}
        self._codes: dict = {}  # raw driver status -> the status decoded from it

    def __getstate__(self):
        d = dict(self.__dict__)
        d["messages"], d["_prepared"], d["_codes"] = {}, {}, {}
        return d

    def _prep(self, B: int):
        prep = self._prepared.get(B)
        if prep is None:
            if len(self._prepared) > 16:
                self._prepared.clear()
            prep = self._prepared[B] = self.hybrid.prepare_strides(
                B, n=self.n, section=self.section, t_max=self.t_max, rtol=self.rtol,
                atol=self.atol, method=self.method, max_steps=self.max_steps)
        return prep

    def __call__(self, X, P):
        X = np.asarray(X, dtype=float)
        prep = self._prepared.get(X.shape[0]) or self._prep(X.shape[0])
        x, t, st = prep.run(X, P)
        ok = st == _STRIDES
        if ok.all():  # the common case: every crossing reached
            return x.copy(), t.copy(), np.zeros(st.shape, dtype=np.int64)
        status = np.where(ok, 0, st)
        # a failed run's message is decoded once per status (decoding costs ~0.1 ms)
        for i in np.flatnonzero(~ok):
            raw = int(st[i])
            code = self._codes.get(raw)
            if code is None:
                code, msg = prep.message(int(i))
                code = code if code != 0 else _INCOMPLETE
                self._codes[raw] = code
                self.messages.setdefault(code, msg)
            status[i] = code
        return x.copy(), t.copy(), status

    def message(self, code: int) -> str:
        from codegen.status import message

        got = self.messages.get(int(code))
        if got:
            return got
        try:
            return message(int(code))
        except (KeyError, ValueError):
            return f"run status {int(code)}"


class SectionOutput:
    """One compiled output of the model at section states ``(X, P) -> (B,)``.

    Evaluated in the hybrid phase's initial mode (its parameter values applied), as a stride
    starting there sees it (:meth:`codegen.hybrid.CompiledHybrid.outputs_at`).
    """

    def __init__(self, hybrid, name: str):
        self.hybrid = hybrid
        self.name = name
        self.index = hybrid.model.output_names.index(name)
        self._prepared: dict = {}

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_prepared"] = {}
        return d

    def __call__(self, X, P):
        X = np.asarray(X, dtype=float)
        B = X.shape[0]
        prep = self._prepared.get(B)
        if prep is None:
            if len(self._prepared) > 16:
                self._prepared.clear()
            prep = self._prepared[B] = self.hybrid.prepare_strides(B, outputs=True)
        return prep.outputs(X, P)[:, self.index].copy()


class LinearForm:
    """``(X, P) -> X @ w``: a section that is a plane in the states."""

    def __init__(self, w):
        self.w = np.asarray(w, dtype=float)

    def __call__(self, X, P):
        return np.asarray(X, dtype=float) @ self.w
