"""Every status a run can end with: one table, its messages, and the one retry rule.

The compiled integrators write a status (an int) instead of raising; this
module owns the numbers. Nothing else in the packages defines one (a test
reads their sources to make sure), so a number means one thing everywhere:
the integrators (:mod:`codegen._abi` mirrors the codes the compiled code
writes, checked by a test), :class:`codegen.CompiledModel`, the sweeps, the
command line and the files they write.

Non-negative statuses are successes, negative ones failures::

     0  SUCCESS                  the end of the output grid (t_end) was reached
     1  EVENT                    a terminal event of the model ended the run
     2  STRIDES                  the requested number of section crossings was reached
    -1  SINGULAR_MASS_MATRIX     a pivot of M(x, p) vanished (detail: the state's row)
    -2  STEP_COLLAPSE            the step size fell below 10 ulp of t
    -3  MAX_STEPS                the step limit was reached
    -4  NONFINITE                a non-finite state or derivative (detail: the state)
    -5  NONFINITE_TEST           the integrator reported success, a test quantity is not finite
    -6  SINGULAR_CONFIGURATION   a closed chain lost rank (a four-bar folding flat)
    -7  INVALID_PARAMETERS       the point failed the model's checks and was not simulated
    -10 MISSING_EVENT            a phase of a sequence ended without the event of its transition
    -11 ZENO                     transitions without time advancing (detail: the transition)
    -12 NO_WAY_OUT               a non-final mode without an outgoing transition was entered
    -13 SINGULAR_IMPACT          the linear solve of an impact reset met a zero pivot
    -14 IMPULSE_SIGN             a sign check of an impact reset failed (an impulse that pulls)
    -15 STRIDES_INCOMPLETE       t_end was reached before the requested section crossings

Examples
--------
>>> from codegen.status import Status, should_retry, message
>>> Status(-6).name
'SINGULAR_CONFIGURATION'
>>> should_retry(Status.STEP_COLLAPSE), should_retry(Status.SINGULAR_CONFIGURATION)
(True, False)
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Status", "MESSAGES", "message", "should_retry", "retry_mask", "is_success",
           "RETRYABLE"]


class Status(IntEnum):
    """The status of a run (see the module docstring for the meaning of each)."""

    SUCCESS = 0
    EVENT = 1
    STRIDES = 2
    SINGULAR_MASS_MATRIX = -1
    STEP_COLLAPSE = -2
    MAX_STEPS = -3
    NONFINITE = -4
    NONFINITE_TEST = -5
    SINGULAR_CONFIGURATION = -6
    INVALID_PARAMETERS = -7
    MISSING_EVENT = -10
    ZENO = -11
    NO_WAY_OUT = -12
    SINGULAR_IMPACT = -13
    IMPULSE_SIGN = -14
    STRIDES_INCOMPLETE = -15


#: Status -> the head of its message (like scipy's ``ivp.MESSAGES``); the model layer adds
#: the details (which state, loop, mode, event or transition, and when).
MESSAGES = {
    Status.SUCCESS: "The run reached its end time.",
    Status.EVENT: "A termination event occurred.",
    Status.STRIDES: "The requested number of section crossings was reached.",
    Status.SINGULAR_MASS_MATRIX: "Singular mass matrix",
    Status.STEP_COLLAPSE: "Step size collapsed: the required step is below 10 ulp of t.",
    Status.MAX_STEPS: "Too many steps: the step cap (`--max-steps`, `max_steps=`) was reached.",
    Status.NONFINITE: "Non-finite state or derivative",
    Status.NONFINITE_TEST: "Non-finite test quantity",
    Status.SINGULAR_CONFIGURATION: "Singular configuration",
    Status.INVALID_PARAMETERS: "Invalid parameter point (not simulated)",
    Status.MISSING_EVENT: "A phase ended without the event that starts the next one",
    Status.ZENO: "Zeno behaviour",
    Status.NO_WAY_OUT: "No way out",
    Status.SINGULAR_IMPACT: "Singular impact matrix",
    Status.IMPULSE_SIGN: "Impulse of the wrong sign",
    Status.STRIDES_INCOMPLETE: "Too few section crossings",
}

#: The failures of the integration method, which another method may not meet: a run that
#: ended with one of these is retried once (with the stiff method). The others are
#: properties of the model or of the parameter point (a singular configuration, an invalid
#: point, a hybrid model's Zeno loop or dead end): another method meets them again.
RETRYABLE = frozenset({Status.SINGULAR_MASS_MATRIX, Status.STEP_COLLAPSE, Status.MAX_STEPS,
                       Status.NONFINITE, Status.NONFINITE_TEST})


def should_retry(status) -> bool:
    """Whether a run that ended with ``status`` is worth integrating again with another method.

    Parameters
    ----------
    status : int or Status

    Returns
    -------
    bool
        True for the numerical failures of :data:`RETRYABLE`, False for successes and for
        the failures that belong to the model or its parameters.
    """
    return int(status) in RETRYABLE


def retry_mask(statuses):
    """:func:`should_retry` of every entry of an integer array (a boolean array)."""
    import numpy as np

    return np.isin(np.asarray(statuses), np.array(sorted(int(s) for s in RETRYABLE)))


def is_success(status) -> bool:
    """Whether ``status`` (int or array) is a success (non-negative)."""
    return status >= 0


def message(status) -> str:
    """The head of the message of ``status`` (an unknown number says so)."""
    try:
        return MESSAGES[Status(int(status))]
    except ValueError:
        return f"unknown status {int(status)}"
