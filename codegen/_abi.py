"""The named calling convention of the compiled integrators (importable without numba).

Both sides read this module: the numba source (:mod:`codegen._integrators`,
which imports its slot numbers as compile-time constants) and the Python side
(:class:`codegen.CompiledModel`, the hybrid runs, benchmarks, users calling the
integrators from their own numba code). Nothing else knows an argument's
position or a slot's number; :func:`integrate_args` builds the argument tuple
from names.

One driver serves every run. A plain run is a hybrid run with one mode and no
transitions. The arguments of ``integrate`` (``integrate_batch`` takes the
same with a leading batch axis on ``x0``, ``p`` and every output, then the
row range ``lo, hi`` it runs), in order, are :data:`INTEGRATE_ARGS`:

=========  ======================  ===========================================================
name       dtype, shape            meaning
=========  ======================  ===========================================================
kern       int64 (N_KERN,)         C addresses of the model's kernels, by the ``K_*`` slots
x0         float64 (n,)            initial state
p          float64 (n_p,)          parameters (the run copies them: resets write its own copy)
t_eval     float64 (n_t,)          output times, strictly increasing; t_eval[0] is t0, [-1] t_end
ut, uv     float64 (m,), (m, n_u)  piecewise-linear input table (held outside)
atol       float64 (n,)            absolute tolerances
fopt       float64 (N_FOPT,)       real options, by the ``F_*`` slots
iopt       int64 (N_IOPT,)         integer options, by the ``O_*`` slots
ev_cfg     int64 (n_m, 3, n_e)     per mode: ``[EV_TERMINAL]``, ``[EV_DIRECTION]``, ``[EV_ACTIVE]``
modes      int64 (n_m, N_MODE)     per mode, by the ``M_*`` slots
mode_p     float64 (n_m, n_p)      per mode, the parameter values it sets (NaN: not set)
trans      int64 (n_tr, N_TRANS)   per transition, by the ``T_*`` slots
out_x      float64 (n_t, n)        states on t_eval (written when ``O_DENSE`` is 1)
out_y      float64 (n_t, n_y)      outputs on t_eval (when ``O_WANT_Y`` is 1)
out_m      int64 (n_t,)            the mode of each row
elog       float64 (n_ev, 2 + n)   every event: ``[t, event index, x...]``
tlog       float64 (n_tl, 2 + 2n)  every transition: ``[t, transition index, x before, x after]``
slog       float64 (n_s, 1 + n)    section crossings: ``[t, x...]``
info       int64 (N_INFO,)         counters and the status, by the ``I_*`` slots
finfo      float64 (N_FINFO,)      final time etc., by the ``FI_*`` slots
xf         float64 (n,)            the final state (at t_reached, after the last reset)
=========  ======================  ===========================================================

Logs keep their first rows; counts beyond their length are still counted in
``info``. The statuses the compiled code writes are those of
:mod:`codegen.status` (the ``ST_*`` names below are their values).

Kernels (``kern`` slots) are C functions::

    int rhs(double t, const double *x, const double *u, const double *p, double *xdot)
    int outputs(double t, const double *x, const double *u, const double *p, double *y)
    int events(double t, const double *x, const double *u, const double *p, double *g)
    int reset(long k, double t, const double *x, const double *u, const double *p, double *out)

The first three return 0 or ``1 + i`` (the mass-matrix pivot of state ``i`` is
singular). ``reset`` applies reset ``k`` at the state just before the event:
it writes the new state to ``out[0:n]`` and the new parameters to
``out[n:n + n_p]`` (both complete), may use ``out[n + n_p:]`` as work space
(``O_RESET_WORK`` entries), and returns :data:`RESET_OK`,
:data:`RESET_SINGULAR` (a linear-solve reset met a zero pivot) or
``RESET_SIGN + j`` (sign check ``j`` of the reset failed).

The ``K_JAC`` slot, when not 0, is the model's analytic Jacobian
(:mod:`codegen.derivatives`, kernel ``jac``), a kernel of the same signature
writing ``dxdot/dx`` row major into ``out[0:n*n]``: Radau IIA and Rosenbrock
then use it instead of forward differences (which cost ``n`` rhs evaluations
each). With 0 they difference the rhs as before, to the same bits.
"""

from __future__ import annotations

from .status import Status

__all__ = ["INTEGRATE_ARGS", "BATCH_ARGS", "integrate_args"]

#: argument names of ``integrate`` in order (``integrate_batch``: the same names)
INTEGRATE_ARGS = ("kern", "x0", "p", "t_eval", "ut", "uv", "atol", "fopt", "iopt", "ev_cfg",
                  "modes", "mode_p", "trans", "out_x", "out_y", "out_m", "elog", "tlog", "slog",
                  "info", "finfo", "xf")
#: arguments that carry a leading batch axis in ``integrate_batch``
BATCH_ARGS = ("x0", "p", "out_x", "out_y", "out_m", "elog", "tlog", "slog", "info", "finfo",
              "xf")

# -- kern: kernel addresses --------------------------------------------------------------
K_RHS = 0
K_OUTPUTS = 1
K_EVENTS = 2
K_AUTONOMOUS = 3  # 1 when f depends on neither t nor u (no df/dt column for Rosenbrock)
K_RESET = 4
K_JAC = 5  # dxdot/dx (n x n, row major; 0: finite differences), for Radau IIA and Rosenbrock
N_KERN = 6

# -- fopt: real options ------------------------------------------------------------------
F_RTOL = 0
F_H_MAX = 1  # largest step (inf: none)
F_H_FIRST = 2  # first step of each segment (0: chosen as scipy's select_initial_step)
F_ZENO_DT = 3  # a transition within this time of the previous one counts towards Zeno
N_FOPT = 4

# -- iopt: integer options ---------------------------------------------------------------
O_METHOD = 0  # METHOD_*
O_MAX_STEPS = 1  # accepted steps in the whole run
O_WANT_Y = 2  # 1: compute the outputs on t_eval
O_DENSE = 3  # 1: write the states on t_eval (0: only xf, the logs and the counters)
O_MODE0 = 4  # the initial mode
O_SECTION = 5  # the section event's index (-1: none)
O_STRIDES = 6  # stop at this many section crossings (0: run to t_end)
O_MAX_ZENO = 7  # transitions in a row within F_ZENO_DT that end the run with ST_ZENO
O_RESET_WORK = 8  # length of the reset kernel's out buffer beyond n + n_p
N_IOPT = 9

METHOD_DOPRI5 = 0
METHOD_ROSENBROCK23 = 1
METHOD_RADAU5 = 2

# -- ev_cfg rows -------------------------------------------------------------------------
EV_TERMINAL = 0
EV_DIRECTION = 1
EV_ACTIVE = 2
N_EV_CFG = 3

# -- modes columns -----------------------------------------------------------------------
M_FINAL = 0  # 1: the mode needs no outgoing transition (the run stays in it)
N_MODE = 1

# -- trans columns -----------------------------------------------------------------------
T_SOURCE = 0
T_EVENT = 1
T_TARGET = 2
T_RESET = 3  # the reset kernel's k, or -1: no reset
N_TRANS = 4

# -- info: counters and status -----------------------------------------------------------
I_STATUS = 0
I_DETAIL = 1  # the state, loop, mode or transition the status is about
I_NRHS = 2
I_NSTEPS = 3
I_NOUT = 4  # rows of t_eval written
I_NEVENTS = 5
I_NREJECT = 6
I_NJAC = 7
I_NTRANS = 8
I_NSECTION = 9
I_MODE = 10  # the mode at the end
I_DETAIL2 = 11  # the failed sign check of ST_IMPULSE_SIGN
N_INFO = 12

# -- finfo -------------------------------------------------------------------------------
FI_T = 0  # where the run stopped
FI_H = 1  # the last step size
N_FINFO = 2

# -- reset kernel returns ----------------------------------------------------------------
RESET_OK = 0
RESET_SINGULAR = 1
RESET_SIGN = 2

# -- statuses (the numbers are codegen.status's) -----------------------------------------
ST_SUCCESS = int(Status.SUCCESS)
ST_EVENT = int(Status.EVENT)
ST_STRIDES = int(Status.STRIDES)
ST_SINGULAR = int(Status.SINGULAR_MASS_MATRIX)
ST_STEP_COLLAPSE = int(Status.STEP_COLLAPSE)
ST_MAX_STEPS = int(Status.MAX_STEPS)
ST_NONFINITE = int(Status.NONFINITE)
ST_ZENO = int(Status.ZENO)
ST_NO_WAY_OUT = int(Status.NO_WAY_OUT)
ST_SINGULAR_IMPACT = int(Status.SINGULAR_IMPACT)
ST_IMPULSE_SIGN = int(Status.IMPULSE_SIGN)
ST_STRIDES_INCOMPLETE = int(Status.STRIDES_INCOMPLETE)


def integrate_args(**named) -> tuple:
    """The arguments of ``integrate``/``integrate_batch`` in their order, from their names.

    Raises
    ------
    TypeError
        If a name is missing or unknown.
    """
    missing = [k for k in INTEGRATE_ARGS if k not in named]
    extra = [k for k in named if k not in INTEGRATE_ARGS]
    if missing or extra:
        raise TypeError(f"integrate arguments: missing {missing}, unknown {extra}")
    return tuple(named[k] for k in INTEGRATE_ARGS)
