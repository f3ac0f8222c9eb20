"""The results of compiled runs: one run, a batch, the section crossings of a batch.

Every result carries its status (:mod:`codegen.status`) and message; a hybrid
run's also the mode of every output row, its transitions and its section
crossings. Plain runs are hybrid runs with one mode (``mode`` all 0, no
transitions).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import status as _status
from .status import Status

__all__ = ["SimulationResult", "PlainSuccess", "BatchResult", "StridesResult", "TransitionRecord"]


def _message(status, detail, state_names, t_reached):
    base = _status.message(status)
    if status == Status.SINGULAR_MASS_MATRIX:
        name = state_names[detail] if 0 <= detail < len(state_names) else f"#{detail}"
        return (f"{base}: the pivot of the row of state `{name}` (index {detail}) is below "
                f"1e-12 times the largest diagonal entry at t = {t_reached:.9g}; a parameter "
                "that zeroes that row's inertia (mass, inductance, ...) makes M singular, and "
                "so do inertias more than 12 orders of magnitude apart (an extreme value)")
    if status == Status.NONFINITE:
        name = state_names[detail] if 0 <= detail < len(state_names) else f"#{detail}"
        msg = f"{base} (state `{name}`) near t = {t_reached:.9g}."
        if t_reached == 0.0:  # at the start: the initial state itself
            msg += (" The right-hand side is not finite at the initial state: check x0 (a "
                    "closed chain needs an assembled, consistent state, not zeros; give one "
                    "with --x0 or an initial state of the model).")
        return msg
    if status in (Status.STEP_COLLAPSE, Status.MAX_STEPS):
        return f"{base} Reached t = {t_reached:.9g}."
    return base


@dataclass(slots=True, repr=False)
class SimulationResult:
    """One simulation.

    Attributes
    ----------
    t : ndarray, shape (n_out,)
        The ``t_eval`` points reached (all of them on success).
    x : ndarray, shape (n_out, n_states)
    y : ndarray, shape (n_out, n_outputs) or None
        Outputs, when asked for.
    status : int
        See :mod:`codegen.status`; 0 success, 1 terminal event, 2 the strides asked for,
        negative: failure.
    message : str
    t_events : dict of str -> ndarray
        Event times per event name.
    x_events : dict of str -> ndarray, shape (k, n_states)
    n_rhs, n_steps, n_rejected, n_jac : int
        RHS evaluations, accepted steps, rejected steps, Jacobians.
    t_reached : float
        Where the integration stopped.
    state_names, output_names : tuple of str
    mode : ndarray of int, shape (n_out,)
        The mode of every row (all 0 for a plain run).
    mode_names : tuple of str
    transitions : tuple of TransitionRecord
        Every transition taken, in order (a hybrid run's event log).
    t_sections : ndarray, shape (k,)
    x_sections : ndarray, shape (k, n_states)
        The section crossings (for a guard that is the section: the state after its reset).
    x_final : ndarray, shape (n_states,)
        The state where the run stopped (after the last reset).
    final_mode : int
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray | None
    status: int
    message: str
    t_events: dict
    x_events: dict
    n_rhs: int
    n_steps: int
    n_rejected: int
    n_jac: int
    t_reached: float
    state_names: tuple = ()
    output_names: tuple = ()
    status_detail: int = 0
    mode: np.ndarray | None = None
    mode_names: tuple = ()
    transitions: tuple = ()
    t_sections: np.ndarray | None = None
    x_sections: np.ndarray | None = None
    x_final: np.ndarray | None = None
    final_mode: int = 0

    @property
    def success(self) -> bool:
        """True when the run reached the end of ``t_eval`` or a terminal event."""
        return self.status >= 0

    def __repr__(self) -> str:
        ev = {k: len(v) for k, v in self.t_events.items()}
        return (f"SimulationResult(status={self.status}, message={self.message!r}, "
                f"n_out={len(self.t)}, t_reached={self.t_reached:.6g}, n_rhs={self.n_rhs}, "
                f"n_steps={self.n_steps}, events={ev})")


class _Lazy:
    """A field of :class:`SimulationResult` made on first read (then kept in its slot).

    ``make(result)`` builds the value; assigning the field stores it as usual.
    """

    __slots__ = ("slot", "make")

    def __init__(self, name, make):
        self.slot = SimulationResult.__dict__[name]  # the dataclass's slot descriptor
        self.make = make

    def __get__(self, obj, cls=None):
        if obj is None:
            return self
        try:
            return self.slot.__get__(obj, cls)
        except AttributeError:  # not read yet
            v = self.make(obj)
            self.slot.__set__(obj, v)
            return v

    def __set__(self, obj, value):
        self.slot.__set__(obj, value)

    def __delete__(self, obj):
        self.slot.__delete__(obj)


class PlainSuccess(SimulationResult):
    """A :class:`SimulationResult` of a plain run that reached ``t_eval[-1]`` without events.

    Made by :meth:`codegen._call.CallPlan.call` on its fast path without building the fields
    that such a run always has the same way: ``t_events`` and ``x_events`` (empty per event),
    ``mode`` (all 0: one mode, no transitions), ``mode_names`` and ``transitions`` (empty),
    ``t_sections`` and ``x_sections`` (None). Each is made on first read, as a fresh object
    equal to what the general decoding gives (measured: 0.5 us of a 8.5 us call saved).
    Every attribute reads and assigns as on :class:`SimulationResult`.
    """

    __slots__ = ("_plan", "_n")

    t_events = _Lazy("t_events", lambda r: r._plan.empty_t.copy())
    x_events = _Lazy("x_events", lambda r: r._plan.empty_x.copy())
    mode = _Lazy("mode", lambda r: np.zeros(r._n, dtype=np.int64))
    mode_names = _Lazy("mode_names", lambda r: ())
    transitions = _Lazy("transitions", lambda r: ())
    t_sections = _Lazy("t_sections", lambda r: None)
    x_sections = _Lazy("x_sections", lambda r: None)


@dataclass(frozen=True, repr=False)
class BatchResult:
    """B simulations on one ``t_eval`` grid.

    Rows of a failed run beyond ``n_out[b]`` are NaN padding; use
    :meth:`run` for run ``b`` with the padding cut off.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
    x : ndarray, shape (B, n_t, n_states)
    y : ndarray, shape (B, n_t, n_outputs) or None
    status : ndarray of int, shape (B,)
    n_out : ndarray of int, shape (B,)
    n_rhs, n_steps, n_rejected : ndarray of int, shape (B,)
    t_events : list of dict of str -> ndarray
        Per run, event times per event name.
    x_events : list of dict of str -> ndarray
    messages : tuple of str
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray | None
    status: np.ndarray
    status_detail: np.ndarray
    n_out: np.ndarray
    n_rhs: np.ndarray
    n_steps: np.ndarray
    n_rejected: np.ndarray
    n_jac: np.ndarray
    t_reached: np.ndarray
    t_events: list
    x_events: list
    messages: tuple
    state_names: tuple = ()
    output_names: tuple = ()
    mode: np.ndarray | None = None
    x_final: np.ndarray | None = None
    final_mode: np.ndarray | None = None
    n_transitions: np.ndarray | None = None

    @property
    def success(self) -> np.ndarray:
        """Per run, whether it succeeded (status >= 0)."""
        return self.status >= 0

    def run(self, b: int) -> SimulationResult:
        """Run ``b`` as a :class:`SimulationResult`."""
        k = int(self.n_out[b])
        return SimulationResult(
            t=self.t[:k], x=self.x[b, :k], y=None if self.y is None else self.y[b, :k],
            status=int(self.status[b]), message=self.messages[b],
            t_events=self.t_events[b], x_events=self.x_events[b], n_rhs=int(self.n_rhs[b]),
            n_steps=int(self.n_steps[b]), n_rejected=int(self.n_rejected[b]),
            n_jac=int(self.n_jac[b]), t_reached=float(self.t_reached[b]),
            state_names=self.state_names, output_names=self.output_names,
            status_detail=int(self.status_detail[b]),
            mode=None if self.mode is None else self.mode[b, :k],
            x_final=None if self.x_final is None else self.x_final[b],
            final_mode=0 if self.final_mode is None else int(self.final_mode[b]))

    def __len__(self) -> int:
        return self.x.shape[0]

    def __repr__(self) -> str:
        ok = int(np.sum(self.status >= 0))
        return (f"BatchResult(B={len(self)}, n_t={len(self.t)}, succeeded={ok}, "
                f"failed={len(self) - ok}, n_rhs_total={int(np.sum(self.n_rhs))})")




@dataclass(frozen=True)
class TransitionRecord:
    """One transition of a hybrid run.

    Attributes
    ----------
    t : float
        The event time.
    name : str
        The transition's name (``"<source>-><target>"`` unless named).
    event : str
        Its guard event.
    source, target : str
        The modes.
    x_before, x_after : ndarray, shape (n_states,)
        The state at the event, before and after the reset.
    """

    t: float
    name: str
    event: str
    source: str
    target: str
    x_before: np.ndarray = field(repr=False)
    x_after: np.ndarray = field(repr=False)


@dataclass(slots=True, repr=False)
class StridesResult:
    """B runs to their n-th section crossing (:meth:`CompiledModel.strides`).

    Attributes
    ----------
    x : ndarray, shape (B, n_states)
        The state at the n-th crossing (NaN where the run did not reach it).
    t : ndarray, shape (B,)
        Its time (NaN where not reached).
    status : ndarray of int, shape (B,)
        ``Status.STRIDES`` (2) where the crossing was reached; else why not.
    messages : tuple of str
    t_sections : ndarray, shape (B, n)
    x_sections : ndarray, shape (B, n, n_states)
        Every crossing up to the n-th (NaN padding).
    n_sections : ndarray of int, shape (B,)
    x_final : ndarray, shape (B, n_states)
        Where each run stopped (the n-th crossing, or the failure point).
    t_final : ndarray, shape (B,)
    final_mode : ndarray of int, shape (B,)
    n_rhs, n_steps, n_transitions : ndarray of int, shape (B,)
    state_names : tuple of str
    """

    x: np.ndarray
    t: np.ndarray
    status: np.ndarray
    messages: tuple
    t_sections: np.ndarray
    x_sections: np.ndarray
    n_sections: np.ndarray
    x_final: np.ndarray
    t_final: np.ndarray
    final_mode: np.ndarray
    n_rhs: np.ndarray
    n_steps: np.ndarray
    n_transitions: np.ndarray
    state_names: tuple = ()

    @property
    def success(self) -> np.ndarray:
        """Per run, whether the n-th crossing was reached."""
        return self.status == Status.STRIDES

    def __len__(self) -> int:
        return self.x.shape[0]

    def __repr__(self) -> str:
        ok = int(np.sum(self.success))
        return f"StridesResult(B={len(self)}, reached={ok}, failed={len(self) - ok})"
