"""A run of a model's phase (:class:`Run`), its output grid, and joining phase runs.

Split from :mod:`bondleg.runtime`, which makes the runs; everything here is data.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, replace

import numpy as np

from bondgraph.errors import ModelError

from . import plots
from .notebook import run_html

__all__ = ["Run", "grid", "MAX_OUTPUT_VALUES"]

#: Largest output a run may ask for: grid points x (states + outputs) values (~400 MB).
MAX_OUTPUT_VALUES = 50_000_000


#: how a run loads its model again: :mod:`bondleg.runtime` (which imports this module, so
#: this module does not import it) puts its ``load_model`` here
MODEL_LOADER: list = []


@dataclass(slots=True, repr=False)
class Run:
    """One simulation of a model's phase (or phase sequence).

    Attributes
    ----------
    model, phase, parameter_set : str
    t : ndarray, shape (n,)
    x : ndarray, shape (n, n_states)
    y : ndarray, shape (n, n_outputs) or None
        The outputs asked for, named in `output_names`.
    status : int
        0 end reached, 1 a terminal event ended it, negative: failure (see `message`).
    message : str
    t_events, x_events : dict
        Event times and states per event name.
    values : dict
        The parameter values used (the last phase's, for a sequence).
    segment : ndarray of int, shape (n,)
        Index of the phase each row belongs to (0 for a single phase); for a hybrid
        phase, the index of the mode.
    segments : tuple of str
        The phases, in order; for a hybrid phase, its modes.
    t_end : float
        Where the run stopped.
    transitions : tuple of codegen.results.TransitionRecord
        A hybrid run's event log: time, transition, modes, state before and after.
    t_sections, x_sections : ndarray, shapes (k,), (k, n_states)
        A hybrid run's section crossings.
    """

    model: str
    phase: str
    parameter_set: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray | None
    state_names: tuple
    output_names: tuple
    status: int
    message: str
    t_events: dict
    x_events: dict
    values: dict
    segment: np.ndarray
    segments: tuple
    t_end: float
    n_rhs: int = 0
    method: str = "dopri5"
    zero: tuple = ()
    n_steps: int = 0
    transitions: tuple = ()
    t_sections: np.ndarray | None = None
    x_sections: np.ndarray | None = None
    #: what `load_model` takes to load this run's model again (its name or file)
    model_ref: str = ""

    @property
    def success(self) -> bool:
        return self.status >= 0

    def _model(self, model=None):
        load_model = MODEL_LOADER[0]  # bondleg.runtime.load_model
        if model is not None:
            return load_model(model)
        return load_model(self.model_ref or self.model)

    def animate(self, out, *, model=None, trace=(), fps: float = 30.0, speed: float = 1.0,
                dpi: float = 100.0, at: float | None = None):
        """Write the mechanism's movie (.mp4, .gif), HTML player (.html) or a still (.png).

        See :func:`bondleg.animate.animate`; `trace` names points to trace
        (``"foot"``, ``"toe"``, ``"lower.S"``). Returns the path written.
        """
        from .animate import animate

        return animate(self, self._model(model), out, trace=trace, fps=fps, speed=speed,
                       dpi=dpi, at=at)

    def plot(self, columns=None, *, model=None, paths: bool = True):
        """The run's states and outputs over time (a matplotlib Figure, angles in degrees).

        `columns` default to the model's plot columns; `paths` adds a panel of x
        against y for every point output pair (``toe_x``, ``toe_y``).
        """
        spec = self._model(model).spec if (model is not None or self.model_ref) else None
        return plots.run_figure(self, spec, columns=columns, paths=paths)

    def to_pandas(self):
        """A ``pandas.DataFrame``: ``t``, ``phase`` (name), every state and output column."""
        try:
            import pandas as pd
        except ImportError:
            raise ModelError("Run.to_pandas needs pandas (pip install pandas); "
                             "Run.t, Run.x and Run.y are numpy arrays") from None
        data = {"t": self.t, "phase": [self.segments[int(k)] for k in self.segment]}
        for k, n in enumerate(self.state_names):
            data[n] = self.x[:, k]
        if self.y is not None:
            for k, n in enumerate(self.output_names):
                data[n] = self.y[:, k]
        return pd.DataFrame(data)

    def _repr_html_(self) -> str:
        return run_html(self)

    def column(self, name: str) -> np.ndarray:
        """A state or an output by name."""
        if name in self.state_names:
            return self.x[:, self.state_names.index(name)]
        if self.y is not None and name in self.output_names:
            return self.y[:, self.output_names.index(name)]
        known = list(self.state_names) + list(self.output_names)
        close = difflib.get_close_matches(name, known, n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ModelError(f"run of {self.model!r}: no state or output {name!r}{hint}")

    def __repr__(self) -> str:
        return (f"Run({self.model}, {self.phase}, {self.parameter_set}, n={len(self.t)}, "
                f"t_end={self.t_end:.6g}, status={self.status}: {self.message})")


def grid(t0: float, t1: float, dt: float, *, n_values: int = 1) -> np.ndarray:
    """Output times on the global grid ``k dt`` from `t0` to `t1`, with `t0` and `t1` included.

    A phase that starts between grid points (after an event) starts at `t0`
    and continues on ``k dt``, so the rows of consecutive phases share one grid.

    Raises
    ------
    ModelError
        If the grid times `n_values` values per row would exceed :data:`MAX_OUTPUT_VALUES`.
    """
    rows = (t1 - t0) / dt + 3  # a float first: t1/dt can overflow an integer
    if not math.isfinite(rows) or rows * max(n_values, 1) > MAX_OUTPUT_VALUES:
        gib = rows * max(n_values, 1) * 8 / 2**30
        raise ModelError(
            f"the output would have {rows:,.0f} rows x {n_values} values ({gib:.3g} GiB); the "
            f"limit is {MAX_OUTPUT_VALUES:,} values: raise `dt` or shorten `t_end`")
    k0 = math.ceil(t0 / dt - 1e-9)
    k1 = math.floor(t1 / dt + 1e-9)
    n = max(k1 - k0 + 1, 0) + 2
    if n * max(n_values, 1) > MAX_OUTPUT_VALUES:
        gib = n * max(n_values, 1) * 8 / 2**30
        raise ModelError(
            f"the output would have {n:,} rows x {n_values} values ({gib:.3g} GiB); the limit is "
            f"{MAX_OUTPUT_VALUES:,} values: raise `dt` or shorten `t_end`")
    te = np.arange(k0, k1 + 1) * dt
    eps = 1e-12 * max(1.0, abs(t1))
    if not te.size or te[0] > t0 + eps:
        te = np.concatenate([[t0], te])
    else:
        te[0] = t0
    if te[-1] < t1 - eps:
        te = np.append(te, t1)
    if len(te) < 2:
        te = np.array([t0, t1])
    return te


def _replace(run: Run, **kw) -> Run:
    return replace(run, **kw)


def _join(name: str, runs: list) -> Run:
    first, last = runs[0], runs[-1]
    keep = []
    for k, r in enumerate(runs):
        if k == 0:
            keep.append(np.arange(len(r.t)))
        else:  # the first row repeats the previous phase's event state at the same time
            keep.append(np.arange(1, len(r.t)) if len(r.t) > 1 else np.arange(0))
    t = np.concatenate([r.t[i] for r, i in zip(runs, keep)])
    x = np.concatenate([r.x[i] for r, i in zip(runs, keep)])
    y = None if first.y is None else np.concatenate([r.y[i] for r, i in zip(runs, keep)])
    seg = np.concatenate([np.full(len(i), k, dtype=int) for k, i in enumerate(keep)])
    t_events, x_events = {}, {}
    for r in runs:
        for k, v in r.t_events.items():
            t_events[k] = np.concatenate([t_events.get(k, np.zeros(0)), v])
            x_events[k] = np.concatenate([x_events.get(k, np.zeros((0, x.shape[1]))), r.x_events[k]])
    msg = "; ".join(f"{r.phase}: {r.message.rstrip('.')}" for r in runs)
    return Run(model=first.model, phase=name, parameter_set=first.parameter_set, t=t, x=x, y=y,
               state_names=first.state_names, output_names=first.output_names,
               status=last.status, message=msg, t_events=t_events, x_events=x_events,
               values=last.values, segment=seg, segments=tuple(r.phase for r in runs),
               t_end=last.t_end, n_rhs=sum(r.n_rhs for r in runs), method=last.method,
               zero=first.zero, n_steps=sum(r.n_steps for r in runs))
