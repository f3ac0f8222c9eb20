"""Repeated :meth:`codegen.CompiledModel.simulate` calls: options checked once, arguments kept.

A :class:`CallPlan` holds the driver's argument list of one set of options
(tolerances, method, events, outputs, limits) with every option checked and every
buffer that is copied out after the run (the event log, counters, the mode of every
row) allocated; a call then checks ``x0``, ``p`` and ``t_eval`` with one fused test,
puts them in the list, allocates the arrays the result keeps (its states, outputs and
final state) and calls the driver's compiled overload. A run that succeeds without
events is read back as a :class:`~codegen.results.PlainSuccess`, whose always-alike
fields are made when read; any other run goes through the model's general decoding.
Arguments the fused test does not pass (other layouts, lists, a new longer grid,
non-finite values) take :meth:`CallPlan.checked`: the same checks and messages as the
first call.

Measured on the double pendulum (t_end 0.01, 2 cores, CPU time; see
benchmarks/bench_calls.py and benchmarks/calls_results.json): 20.2 us per ``simulate``
at first, with 4.4 us in the driver call; then 5.5 us above the driver under load 4;
now 3.3 us above it under load 1.4 (main before: 4.7 us in the same run).
"""

from __future__ import annotations

import math

import numpy as np

from . import _abi as A
from . import _cdrive, integrators
from .errors import CodegenError
from .results import PlainSuccess, SimulationResult
from .status import MESSAGES, Status

__all__ = ["CallPlan", "check_state", "check_params"]

_F64 = np.dtype(np.float64)
_TWO = (2,)
_ND, _empty, isfinite, _new = np.ndarray, np.empty, math.isfinite, object.__new__
_STATUS, _NEVENTS, _NOUT, _NRHS, _NSTEPS, _NREJECT, _NJAC, _DETAIL, _MODE = (
    A.I_STATUS, A.I_NEVENTS, A.I_NOUT, A.I_NRHS, A.I_NSTEPS, A.I_NREJECT, A.I_NJAC,
    A.I_DETAIL, A.I_MODE)
_FI_T = A.FI_T
_SUCCESS = MESSAGES[Status.SUCCESS]
_READY = integrators.READY
_IX0, _IP, _ITE = (A.INTEGRATE_ARGS.index(k) for k in ("x0", "p", "t_eval"))
_IOX, _IOY, _IOM, _IXF = (A.INTEGRATE_ARGS.index(k) for k in ("out_x", "out_y", "out_m", "xf"))
_I64 = np.int64
#: ndarray.flags bits NPY_ARRAY_C_CONTIGUOUS | NPY_ARRAY_ALIGNED | NPY_ARRAY_WRITEABLE: the
#: layout the driver was compiled for (one read of ``flags.num``; a 1-d C-contiguous array of
#: the right length has unit stride, and numba types a length-1 array by the same flag)
_CWA = 0x0001 | 0x0100 | 0x0400


def _plain(a, n: int) -> bool:
    """Whether `a` is already what the driver takes: a writeable, aligned, C-contiguous
    float64 vector of `n` entries (then it is passed as it is)."""
    return (type(a) is np.ndarray and a.dtype is _F64 and a.shape == (n,)
            and a.flags.num & _CWA == _CWA)


def hashable(key) -> bool:
    """Whether a plan's options `key` can be kept (an array ``atol`` cannot)."""
    try:
        hash(key)
    except TypeError:
        return False
    return True


def check_state(model, x0) -> np.ndarray:
    """``x0`` as the driver takes it (shape checked; see ``ArgumentChecks._vec``)."""
    if _plain(x0, model.n_states):
        return x0
    return model._vec(x0, model.n_states, "x0", model.state_names)


def check_params(model, p) -> np.ndarray:
    """``p`` as the driver takes it: shape checked, every entry finite.

    A non-finite parameter would make the run fail at its first step with a message about
    the state; this names the parameter instead.
    """
    if p is None:
        pv = model.__dict__.get("_p_default")
        if pv is None:  # the defaults do not change: evaluated once (the driver only reads p)
            pv = model.__dict__["_p_default"] = model.default_params()
            if pv.shape[0] == 0:
                pv = model.__dict__["_p_default"] = np.zeros(1)
        return pv
    pv = p if _plain(p, model.n_params) and model.n_params else model._p(p)
    # one sum decides for almost every vector (a sum of finite values that overflows is
    # looked at entry by entry)
    if not math.isfinite(sum(pv.tolist())) and model.n_params:
        bad = [(model.param_names[i], v) for i, v in enumerate(pv.tolist())
               if not math.isfinite(v)]
        if bad:
            raise CodegenError(
                f"parameter{'s' if len(bad) > 1 else ''} "
                f"{', '.join(f'`{k}` = {v!r}' for k, v in bad)} of model {model.name!r} "
                f"{'are' if len(bad) > 1 else 'is'} not finite; every parameter must be a "
                "finite number (see model.param_names and model.default_params())")
    return pv


class CallPlan:
    """The driver's arguments of one set of ``simulate`` options, for repeated calls.

    Parameters
    ----------
    model : codegen.CompiledModel
    named : dict
        The arguments by name (:func:`codegen._run.build_args`, with the per-thread
        scratch buffers); ``x0``, ``p``, ``t_eval``, ``out_x``, ``out_y`` and ``out_m``
        are replaced at every call.
    outputs : bool
        Whether the result carries outputs.
    want_y : bool
        Whether the driver writes outputs (``outputs`` and the model has some).
    max_events : int
    jac : object
        The model's :attr:`~codegen.CompiledModel.jacobian` the plan was made with (a plan
        made for ``jacobian=None`` is used only while it is still the model's).
    """

    __slots__ = ("model", "names", "args", "outputs", "ny", "max_events", "info", "finfo",
                 "xf", "jac", "empty_t", "empty_x", "xshape", "pshape", "p_default", "n_t",
                 "xt_shape", "yt_shape",
                 "output_names", "state_names", "fn", "te_ok", "p_ok", "ep", "p_plain", "cd")

    def __init__(self, model, named: dict, outputs: bool, want_y: bool, max_events: int, jac):
        self.model = model
        # the options arrays are this plan's own (build_args reuses the thread's scratch ones,
        # which the next plan of other options overwrites)
        named = dict(named, fopt=named["fopt"].copy(), iopt=named["iopt"].copy())
        self.names = tuple(named)
        self.args = list(A.integrate_args(**named))
        self.outputs = bool(outputs)
        self.ny = model.n_outputs if want_y else 0
        self.max_events = max_events
        self.info, self.finfo = named["info"], named["finfo"]
        self.jac = jac
        self.xshape = (model.n_states,)
        self.pshape = (model.n_params,) if model.n_params else (-1,)  # (-1,): never plain
        self.p_default = check_params(model, None)
        self.n_t = -1  # the grid length the mode (and empty outputs) buffers have
        self.te_ok = None  # the bytes of the last grid (not of two points) that passed
        self.p_ok = None  # the bytes of the last p found finite on the fast path
        self.fn = None  # the compiled driver (integrators.entry compiles it on first use)
        self.ep = None  # its overload for plain arguments (None: not looked up, False: none)
        self.cd = None  # the C driver's runner (codegen._cdrive; None: not made, False: none)
        pd = self.p_default
        self.p_plain = bool(pd.dtype == _F64 and pd.ndim == 1 and pd.flags.num & _CWA == _CWA)
        self.output_names = model.output_names if self.outputs else ()
        self.state_names = model.state_names
        # the event dicts of a run without events: empty read-only arrays, shared
        e_t, e_x = np.empty(0), np.empty((0, model.n_states))
        e_t.flags.writeable = e_x.flags.writeable = False
        self.empty_t = {name: e_t for name in model.event_names}
        self.empty_x = {name: e_x for name in model.event_names}

    def call(self, x0, t_eval, p) -> SimulationResult:
        """One run; the result owns its arrays.

        A writeable, aligned, C-contiguous float64 ``x0``/``p`` of the right length (``p``
        finite) and such a ``t_eval`` of two increasing finite times (or the values of the
        last longer grid that passed) are checked by one fused test and go to the driver's
        compiled overload directly (:func:`codegen._jit.entry_point`: these are the types
        it was compiled for); anything else takes :meth:`checked` (the model's checks,
        which name what is wrong) and numba's dispatcher. A run that succeeds without
        events gives a :class:`~codegen.results.PlainSuccess`.
        """
        if p is None:
            p = self.p_default
        fn = self.ep  # the overload (None: not looked up yet, False: none)
        if not (fn and type(x0) is _ND and type(p) is _ND and type(t_eval) is _ND
                and x0.dtype is _F64 and p.dtype is _F64 and t_eval.dtype is _F64
                and x0.shape == self.xshape and p.shape == self.pshape and t_eval.ndim == 1
                and x0.flags.num & p.flags.num & t_eval.flags.num & _CWA == _CWA):
            fn = None
        elif t_eval.shape == _TWO:
            t0, t1 = t_eval.tolist()
            # one sum decides: finite parameters and a finite, positive span (anything
            # else, an overflowing sum of finite values included, is looked at in detail)
            if not (t1 > t0 and isfinite(sum(p.tolist(), t1 - t0))):
                fn = None
        elif t_eval.tobytes() != self.te_ok:
            fn = None  # not the values of the last longer grid that passed
        else:
            pb = p.tobytes()  # the last p found finite again (a sweep over x0): no sum
            if pb != self.p_ok:
                if isfinite(sum(p.tolist())):
                    self.p_ok = pb
                else:
                    fn = None
        if fn is None:
            x0, t_eval, p, plain = self.checked(x0, t_eval, p)
            if plain:
                fn = self.ep
        a = self.args
        a[_IX0] = x0
        a[_IP] = p
        a[_ITE] = t_eval
        n_t = t_eval.shape[0]
        if n_t != self.n_t:
            self.resize(n_t)
        out_x = a[_IOX] = _empty(self.xt_shape)
        if self.outputs:
            out_y = a[_IOY] = _empty(self.yt_shape)
        else:
            out_y = None
        xf = a[_IXF] = _empty(self.xshape)
        if fn:
            fn(*a)
        else:  # through numba's dispatcher (which types the arguments)
            self.dispatch(plain)
        iv = self.info.tolist()
        if iv[_STATUS] != 0 or iv[_NEVENTS] != 0 or iv[_NOUT] != n_t:
            # a failure, a terminal event or events recorded: the general decoding (which
            # copies the shared mode buffer out)
            return self.model._result(t_eval, dict(zip(self.names, a)), self.outputs,
                                      self.max_events)
        r = _new(PlainSuccess)  # the fields every such run has alike are made when read
        r.t = t_eval.copy()
        r.x = out_x
        r.y = out_y
        r.status = 0
        r.message = _SUCCESS
        r.n_rhs = iv[_NRHS]
        r.n_steps = iv[_NSTEPS]
        r.n_rejected = iv[_NREJECT]
        r.n_jac = iv[_NJAC]
        r.t_reached = self.finfo.item(_FI_T)
        r.state_names = self.state_names
        r.output_names = self.output_names
        r.status_detail = iv[_DETAIL]
        r.x_final = xf
        r.final_mode = iv[_MODE]
        r._plan = self
        r._n = n_t
        return r

    def checked(self, x0, t_eval, p) -> tuple:
        """``(x0, t_eval, p, plain)`` checked by the model (raising, naming what is wrong);
        ``plain``: all three have the layout of the driver's compiled overload."""
        model = self.model
        plain = True
        if not (type(x0) is _ND and x0.dtype is _F64 and x0.shape == self.xshape
                and x0.flags.num & _CWA == _CWA):
            x0 = check_state(model, x0)
            plain = False
        if p is None or p is self.p_default:
            p = self.p_default
            plain = plain and self.p_plain
        elif (type(p) is _ND and p.dtype is _F64 and p.shape == self.pshape
              and p.flags.num & _CWA == _CWA):
            if not isfinite(sum(p.tolist())):
                p = check_params(model, p)
        else:
            p = check_params(model, p)
            plain = False
        te = t_eval
        if (type(te) is _ND and te.dtype is _F64 and te.ndim == 1
                and te.flags.num & _CWA == _CWA):
            if te.shape == _TWO:
                t0, t1 = te.tolist()
                if not (t1 > t0 and isfinite(t0) and isfinite(t1)):
                    te = model._t_eval(te)  # raises, naming what is wrong
            else:  # the same values as the last grid checked pass (a repeated grid)
                b = te.tobytes()
                if b != self.te_ok:
                    te = model._t_eval(te)
                    self.te_ok = b
                    plain = False
        else:
            te = model._t_eval(te)
            plain = False
        return x0, te, p, plain

    def dispatch(self, plain: bool) -> None:
        """Run :attr:`args` through numba's dispatcher; after a run with arguments of the
        plain layout, look the compiled overload up (once)."""
        a = self.args
        fn = self.fn
        use_c = _cdrive.wanted()
        if use_c or (use_c is None and fn is None and "integrate" not in _READY):
            # a first run in this process: in C, without loading numba (codegen._cdrive)
            cd = self.cd
            if cd is None:
                fn_c = _cdrive.library() if _cdrive.servable(a) else None
                cd = self.cd = (_cdrive.Runner(fn_c, a, self if use_c is None else None)
                                if fn_c is not None else False)
            if cd:
                cd()
                if plain and self.ep is None:  # the fused fast path of call() takes it now
                    self.ep = cd
                return
        if fn is None:
            fn = self.fn = (_READY.get("integrate") or integrators.entry("integrate", tuple(a)))
        fn(*a)
        if plain and self.ep is None:  # compiled for these types now: found once
            from ._jit import entry_point

            self.ep = entry_point(fn, a) or False

    def resize(self, n_t: int) -> None:
        """The buffers that depend on the grid's length and are not kept by a result: the
        (n_t, 0) outputs of a run without outputs (hold nothing) and the mode of every row
        (a run this plan reads as a success has one mode, 0: its result makes ``mode``
        when read; the general decoding copies it)."""
        self.n_t = n_t
        self.xt_shape, self.yt_shape = (n_t, self.xshape[0]), (n_t, self.ny)
        a = self.args
        a[_IOM] = _empty(n_t, _I64)
        if not self.outputs:
            a[_IOY] = _empty((n_t, self.ny))
