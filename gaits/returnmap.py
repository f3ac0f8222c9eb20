"""The return map of a batched stride function on a Poincare section.

A stride function integrates many strides at once::

    X_next, period, status = stride(X, P)

    X       (B, n_states)   full states ON the section (for example at an apex)
    P       (B, n_params)   one parameter row per stride
    X_next  (B, n_states)   the full state at the next crossing of the section
    period  (B,)            the time between the two crossings
    status  (B,) int        0 ok; anything else a failed stride (see ``messages``)

The return map works on the *reduced* coordinates ``z``: the states that remain after removing

- the section's own fixed coordinates (``section={"body_vy": 0.0}`` at an apex);
- ignored, cyclic coordinates (``ignore=("body_x",)``): carried along at their reference
  value, not part of the map; their advance per stride is reported (the stride length);
- held quantities (:class:`Hold`): a scalar output ``h(X, P)`` (the energy) kept at a value by
  solving for one coordinate (``body_vx``) with a safeguarded 1-D Newton iteration. The value
  is the reference state's own (``h(x_ref, P)`` for every parameter row) unless given; a section
  that is a relation rather than a fixed coordinate (the compass walker's heel strike
  ``phi_st + phi_sw = 0``) is a hold with ``value=0``.

So ``P(z) = reduce(stride(assemble(z, P), P))`` with ``assemble`` filling in the fixed,
ignored and held coordinates.

Jacobian
--------
``DP`` is taken by central differences of whole strides, all ``2 n_reduced + 1`` strides (the
point itself and both neighbours along every coordinate) in ONE call of the stride function.
The step along coordinate ``j`` is ``h_j = fd_step * max(|z_j|, scale_j)`` with
``fd_step = stride_tol ** (1/3)`` by default: the central difference's truncation error
``h^2 |P'''| / 6`` and its rounding error ``stride_tol / h`` are then of the same order,
``stride_tol^(2/3)`` (1e-8 for strides accurate to 1e-12; 2e-7 at 1e-10). Where one neighbour's
stride fails or leaves the bounds the one-sided difference is used (noted in the result); where
both fail the Jacobian fails.

Alternatively ``jacobian(X, P) -> (X_next, Phi, period, status)`` gives the stride together with
the full-state Jacobian ``Phi = dX_next/dX`` (``(B, n, n)``, saltation included, e.g. from
variational equations); the reduced ``DP`` is then ``Phi[red, :] @ dX/dz``, with the held
coordinates' ``ds/dz = -(dh/ds)^-1 dh/dz`` from the implicit-function theorem (central
differences of the hold functions, no strides).

Picklability: to run on worker processes the stride, the hold functions, the messages and the
Jacobians (``jacobian``, ``multiplier_jacobian``) must pickle (module-level functions, or
objects such as a compiled model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from . import jacobians as _jac
from .errors import LEFT_DOMAIN, OK, STRIDE_FAILED, GaitError
from .jacobians import Evaluation, JacobianEvaluation

__all__ = ["Hold", "ReturnMap", "Evaluation", "JacobianEvaluation"]

_QUAD_NODES = np.array([-1.0, 0.0, 1.0, 2.0])  # the closed-form hold's points, in steps d
_QUAD_TOL = 64.0 * np.finfo(float).eps  # a third difference this small (relative): quadratic


@dataclass(frozen=True)
class Hold:
    """A scalar quantity held at a value by solving for one state coordinate.

    Parameters
    ----------
    name : str
        The quantity's name (``"energy"``), used in messages and tables.
    fn : callable (X (B, n_states), P (B, n_params)) -> (B,)
        The batched output function.
    solve_for : str
        The state coordinate eliminated to hold it (``"body_vx"``).
    value : float, optional
        The value to hold; None (default): the reference state's own value ``fn(x_ref, P)``,
        per parameter row.
    bounds : (float, float), optional
        Where `solve_for` may go (exclusive). Default: the half-line of the reference value's
        sign (``(0, inf)`` for a positive forward speed), the whole line for zero. This picks
        the root of a quantity quadratic in a velocity.
    tol : float
        Relative tolerance on the quantity: ``|fn - value| <= tol * max(1, |value|)``.
    max_iter : int
        Newton iterations before the point is declared out of the domain.
    """

    name: str
    fn: Callable
    solve_for: str
    value: float | None = None
    bounds: tuple | None = None
    tol: float = 1e-12
    max_iter: int = 60


def _as_tuple(names, what) -> tuple:
    if isinstance(names, str):
        names = (names,)
    try:
        out = tuple(str(n) for n in names)
    except TypeError:
        raise GaitError(f"`{what}` must be a sequence of names, got {names!r}") from None
    return out


@dataclass(frozen=True, eq=False)
class ReturnMap:
    """The return map of `stride` on a section, over the reduced coordinates.

    Parameters
    ----------
    stride : callable (X (B, n_states), P (B, n_params)) -> (X_next, period, status)
        The batched full-state stride function (module docstring).
    state_names : sequence of str
    x_ref : array_like, shape (n_states,)
        The reference state on the section: the default initial guess, the values of the
        ignored coordinates, and (for holds without a value) the value held.
    section : mapping str -> float
        The coordinates the section fixes (``{"body_vy": 0.0}``).
    ignore : sequence of str
        Cyclic coordinates carried at their `x_ref` value and left out of the map.
    hold : Hold or sequence of Hold
        Quantities held by eliminating one coordinate each.
    conserved : mapping str -> callable (X, P) -> (B,)
        Quantities the stride conserves but that are not held: each gives a trivial
        multiplier 1, named in the results, and Newton takes least-squares steps along the
        family of fixed points they span.
    param_names : sequence of str
        Names of the parameter columns (tables, messages, varied parameters).
    params : array_like, shape (n_params,), optional
        The default parameter row (zeros of length 0 when there are no parameters).
    messages : mapping int -> str or callable int -> str, optional
        The stride function's status messages.
    stride_tol : float
        The relative accuracy of one stride (its integration tolerance): sets the finite
        difference step and the residual's noise floor.
    fd_step : float or sequence of float, optional
        Relative finite-difference step (per reduced coordinate); default
        ``stride_tol ** (1/3)``.
    scale : mapping str -> float, optional
        The size below which a reduced coordinate's step and tolerance stop shrinking
        (default 1 in the coordinate's units).
    bounds : mapping str -> (lo, hi), optional
        The domain of reduced coordinates; Newton steps that leave it are halved, and a point
        that cannot stay inside is ``LEFT_DOMAIN``.
    jacobian : callable (X, P) -> (X_next, Phi, period, status), optional
        The stride with its full-state Jacobian ``dX_next/dX`` (module docstring); used instead
        of finite differences when given.
    multiplier_jacobian : callable (X, P) -> (X_next, Phi, period, status), optional
        The same, used only at the converged fixed points, for their multipliers: Newton
        iterates with central differences of strides (cheaper per step) and the fixed point's
        Jacobian comes from this one (more accurate: variational equations, e.g.
        :func:`codegen.hybrid_jacobian.stride_jacobian`) instead of Richardson's extrapolated
        differences. Where it fails at a point, that point falls back to the differences.
    """

    stride: Callable
    state_names: tuple
    x_ref: np.ndarray
    section: Mapping = field(default_factory=dict)
    ignore: tuple = ()
    hold: tuple = ()
    conserved: Mapping = field(default_factory=dict)
    param_names: tuple = ()
    params: np.ndarray | None = None
    messages: Mapping | Callable | None = None
    stride_tol: float = 1e-10
    fd_step: float | Sequence | None = None
    scale: Mapping = field(default_factory=dict)
    bounds: Mapping = field(default_factory=dict)
    jacobian: Callable | None = None
    multiplier_jacobian: Callable | None = None

    # ------------------------------------------------------------------ construction checks
    def __post_init__(self):
        for nm in ("jacobian", "multiplier_jacobian"):
            if getattr(self, nm) is not None and not callable(getattr(self, nm)):
                raise GaitError(f"`{nm}` must be callable (X, P) -> (X_next, Phi, period, "
                                f"status), got {type(getattr(self, nm)).__name__}")
        if not callable(self.stride):
            raise GaitError(f"`stride` must be callable (X, P) -> (X_next, period, status), "
                            f"got {type(self.stride).__name__}")
        names = _as_tuple(self.state_names, "state_names")
        if not names:
            raise GaitError("`state_names` is empty: name every state of the stride function")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise GaitError(f"`state_names` repeats {dup}")
        object.__setattr__(self, "state_names", names)
        index = {n: i for i, n in enumerate(names)}
        x_ref = np.array(self.x_ref, dtype=float).reshape(-1)
        if x_ref.shape != (len(names),):
            raise GaitError(f"`x_ref` has {x_ref.size} values for {len(names)} states "
                            f"{list(names)}")
        section = {str(k): float(v) for k, v in dict(self.section or {}).items()}
        ignore = _as_tuple(self.ignore, "ignore")
        holds = (self.hold,) if isinstance(self.hold, Hold) else tuple(self.hold or ())
        for h in holds:
            if not isinstance(h, Hold):
                raise GaitError(f"`hold` must hold gaits.Hold objects, got {type(h).__name__}")
            if not callable(h.fn):
                raise GaitError(f"hold `{h.name}`: `fn` must be callable (X, P) -> (B,)")
        used: dict[str, str] = {}
        for role, group in (("section", section), ("ignore", ignore),
                            ("hold", [h.solve_for for h in holds])):
            for n in group:
                if n not in index:
                    raise GaitError(f"`{role}` names `{n}`, which is not a state; the states "
                                    f"are {list(names)}")
                if n in used:
                    raise GaitError(f"state `{n}` is in both `{used[n]}` and `{role}`: each "
                                    "coordinate is fixed, ignored or held, not two of these")
                used[n] = role
        x_ref = x_ref.copy()
        for n, v in section.items():
            x_ref[index[n]] = v
        if not np.all(np.isfinite(x_ref)):
            bad = [n for n, v in zip(names, x_ref) if not math.isfinite(v)]
            raise GaitError(f"`x_ref` is not finite at {bad}")
        reduced = tuple(n for n in names if n not in used)
        if not reduced:
            raise GaitError("no coordinates are left for the map: every state is fixed by the "
                            "section, ignored or held")
        pnames = _as_tuple(self.param_names, "param_names")
        if self.params is None:
            params = np.zeros(len(pnames))
        else:
            params = np.array(self.params, dtype=float).reshape(-1)
        if pnames and params.shape != (len(pnames),):
            raise GaitError(f"`params` has {params.size} values for {len(pnames)} parameter "
                            f"names {list(pnames)}")
        conserved = dict(self.conserved or {})
        for k, fn in conserved.items():
            if not callable(fn):
                raise GaitError(f"conserved quantity `{k}` must be a callable (X, P) -> (B,)")
        for k in conserved:
            if k in {h.name for h in holds}:
                raise GaitError(f"`{k}` is both held and declared conserved: a held quantity "
                                "is removed from the map and has no multiplier")
        stol = float(self.stride_tol)
        if not (0.0 < stol < 1.0):
            raise GaitError(f"`stride_tol` must be in (0, 1), got {self.stride_tol}")
        for k in list(self.scale or {}) + list(self.bounds or {}):
            if k not in reduced:
                raise GaitError(f"`scale`/`bounds` name `{k}`, which is not a reduced "
                                f"coordinate; those are {list(reduced)}")
        scale = np.array([float((self.scale or {}).get(n, 1.0)) for n in reduced])
        if np.any(~(scale > 0)):
            raise GaitError("every `scale` must be positive")
        if self.fd_step is None:
            rel = np.full(len(reduced), stol ** (1.0 / 3.0))
        else:
            rel = np.broadcast_to(np.asarray(self.fd_step, dtype=float),
                                  (len(reduced),)).copy()
            if np.any(~(rel > 0)) or np.any(rel >= 0.5):
                raise GaitError(f"`fd_step` must be in (0, 0.5), got {self.fd_step}")
        lo = np.full(len(reduced), -np.inf)
        hi = np.full(len(reduced), np.inf)
        for k, (a, b) in dict(self.bounds or {}).items():
            j = reduced.index(k)
            lo[j], hi[j] = float(a), float(b)
            if not lo[j] < hi[j]:
                raise GaitError(f"`bounds` of `{k}`: ({a}, {b}) is empty")
        object.__setattr__(self, "x_ref", x_ref)
        object.__setattr__(self, "section", section)
        object.__setattr__(self, "ignore", ignore)
        object.__setattr__(self, "hold", holds)
        object.__setattr__(self, "conserved", conserved)
        object.__setattr__(self, "param_names", pnames)
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "stride_tol", stol)
        object.__setattr__(self, "_index", index)
        object.__setattr__(self, "_reduced", reduced)
        object.__setattr__(self, "_red_idx", np.array([index[n] for n in reduced], dtype=int))
        object.__setattr__(self, "_ign_idx", np.array([index[n] for n in ignore], dtype=int))
        object.__setattr__(self, "_hold_idx", np.array([index[h.solve_for] for h in holds],
                                                       dtype=int))
        object.__setattr__(self, "_scale", scale)
        object.__setattr__(self, "_rel", rel)
        object.__setattr__(self, "_lo", lo)
        object.__setattr__(self, "_hi", hi)
        object.__setattr__(self, "_unbounded", bool(np.all(np.isinf(lo)) and np.all(np.isinf(hi))))

    # ------------------------------------------------------------------ names and shapes
    @property
    def reduced_names(self) -> tuple:
        """The map's coordinates, in state order."""
        return self._reduced

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    @property
    def n_reduced(self) -> int:
        return len(self._reduced)

    @property
    def n_params(self) -> int:
        return int(self.params.size)

    @property
    def z_ref(self) -> np.ndarray:
        """The reference state's reduced coordinates (the default guess)."""
        return self.x_ref[self._red_idx].copy()

    @property
    def scale_vector(self) -> np.ndarray:
        return self._scale.copy()

    @property
    def lower_bounds(self) -> np.ndarray:
        return self._lo.copy()

    @property
    def upper_bounds(self) -> np.ndarray:
        return self._hi.copy()

    def state_index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise GaitError(f"`{name}` is not a state; the states are "
                            f"{list(self.state_names)}") from None

    def param_index(self, name: str) -> int:
        if name not in self.param_names:
            raise GaitError(f"`{name}` is not a parameter; the parameters are "
                            f"{list(self.param_names)}")
        return self.param_names.index(name)

    def message(self, code: int) -> str:
        """The stride function's message for its status `code`."""
        m = self.messages
        text = None
        if callable(m):
            text = m(int(code))
        elif m:
            text = m.get(int(code))
        return str(text) if text else f"stride status {int(code)}"

    def with_params(self, **values) -> "ReturnMap":
        """A copy with some default parameters changed (``rmap.with_params(k=15000.0)``)."""
        p = self.params.copy()
        for k, v in values.items():
            p[self.param_index(k)] = float(v)
        return _replace(self, params=p)

    def with_reference(self, x_ref) -> "ReturnMap":
        """A copy with another reference state (another held energy, other ignored values)."""
        return _replace(self, x_ref=np.asarray(x_ref, dtype=float))

    # ------------------------------------------------------------------ batches
    def param_rows(self, P=None, B: int | None = None) -> np.ndarray:
        """`P` as a ``(B, n_params)`` array (None: the default row repeated)."""
        if P is None:
            P = self.params[None, :]
        P = np.asarray(P, dtype=float)
        if P.ndim == 1:
            P = P[None, :]
        if P.ndim != 2 or P.shape[1] != self.n_params:
            raise GaitError(f"parameter rows must have shape (B, {self.n_params}) for "
                            f"{list(self.param_names)}, got {P.shape}")
        if B is not None and P.shape[0] != B:
            if P.shape[0] != 1:
                raise GaitError(f"{P.shape[0]} parameter rows for {B} points")
            P = np.repeat(P, B, axis=0)
        return P

    def guess_rows(self, guess=None, B: int | None = None) -> np.ndarray:
        """Initial guesses as ``(B, n_reduced)``: full states or reduced ones (None: x_ref)."""
        if guess is None:
            Z = self.z_ref[None, :]
        else:
            Z = np.asarray(guess, dtype=float)
            if Z.ndim == 1:
                Z = Z[None, :]
            if Z.ndim != 2 or Z.shape[1] not in (self.n_states, self.n_reduced):
                raise GaitError(f"a guess must have {self.n_reduced} reduced coordinates "
                                f"{list(self._reduced)} or {self.n_states} states, got shape "
                                f"{Z.shape}")
            if Z.shape[1] == self.n_states and self.n_states != self.n_reduced:
                Z = Z[:, self._red_idx]
        if B is not None and Z.shape[0] != B:
            if Z.shape[0] != 1:
                raise GaitError(f"{Z.shape[0]} guesses for {B} points")
            Z = np.repeat(Z, B, axis=0)
        return np.array(Z, dtype=float)

    def held_targets(self, P) -> np.ndarray:
        """The values held, ``(B, n_holds)``: each hold's `value`, or its value at `x_ref`."""
        P = self.param_rows(P)
        out = np.empty((P.shape[0], len(self.hold)))
        Xr = np.repeat(self.x_ref[None, :], P.shape[0], axis=0)
        for j, h in enumerate(self.hold):
            out[:, j] = (float(h.value) if h.value is not None
                         else np.asarray(h.fn(Xr, P), dtype=float).reshape(-1))
        return out

    def _hold_bounds(self, j):
        h = self.hold[j]
        if h.bounds is not None:
            return float(h.bounds[0]), float(h.bounds[1])
        v = self.x_ref[self._hold_idx[j]]
        return (0.0, math.inf) if v > 0 else (-math.inf, 0.0) if v < 0 else (-math.inf, math.inf)

    def assemble(self, Z, P, targets=None, start=None):
        """Full states on the section from reduced coordinates: ``(X, status, messages)``.

        The fixed coordinates take the section's values, the ignored ones `x_ref`'s, the
        reduced ones `Z`'s, and each held coordinate is solved so that its quantity takes its
        target (safeguarded Newton in the coordinate, the derivative by a forward difference of
        relative step 1e-7 taken in the same call of the hold function). Rows whose hold cannot
        be met get ``LEFT_DOMAIN``.

        `targets` (``(B, n_holds)``) skips recomputing :meth:`held_targets`; `start`
        (``(B, n_states)``) gives the held coordinates' starting values (default `x_ref`'s;
        Newton passes its last iterate's, which saves hold iterations).
        """
        Z = np.asarray(Z, dtype=float)
        B = Z.shape[0]
        P = self.param_rows(P, B)
        X = np.repeat(self.x_ref[None, :], B, axis=0)
        if start is not None and self.hold:
            hc = self._hold_idx
            Sh = np.asarray(start, dtype=float)[:, hc]
            X[:, hc] = np.where(np.isnan(Sh), X[:, hc], Sh)
        X[:, self._red_idx] = Z
        status = np.zeros(B, dtype=np.int64)
        msgs = [""] * B
        if not self.hold:
            return X, status, msgs
        T = self.held_targets(P) if targets is None else np.asarray(targets, dtype=float)
        if len(self.hold) == 1:
            self._solve_hold(X, P, 0, T[:, 0], status == OK, status, msgs)
        else:
            self._solve_holds(X, P, T, status, msgs)
        return X, status, msgs

    def _solve_holds(self, X, P, T, status, msgs):
        """Several holds at once: Newton on the vector of quantities in their coordinates.

        The held coordinates are coupled in general (the two closure equations of a loop in
        two angles), so they are solved together: per iteration one call of each hold
        function at the ``k + 1`` points ``s`` and ``s + d_j e_j`` (forward differences of
        relative step 1e-7), a ``k x k`` solve per row, steps kept inside each coordinate's
        bounds (halfway to a bound they would cross).
        """
        k = len(self.hold)
        cols = self._hold_idx
        rows = np.flatnonzero(status == OK)
        if rows.size == 0:
            return
        Xs, Ps, tg = X[rows], P[rows], T[rows]
        m = rows.size
        bnds = [self._hold_bounds(j) for j in range(k)]
        tol = np.array([h.tol for h in self.hold])[None, :] * np.maximum(1.0, np.abs(tg))
        s = Xs[:, cols].copy()
        s0 = s.copy()
        Xk = np.tile(Xs, (k + 1, 1))
        Pk = np.tile(Ps, (k + 1, 1))
        max_iter = max(h.max_iter for h in self.hold)
        done = np.zeros(m, dtype=bool)
        r = np.full((m, k), np.nan)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for _ in range(max_iter):
                d = 1e-7 * np.maximum(1.0, np.abs(s))
                for b in range(k + 1):
                    Xk[b * m:(b + 1) * m][:, cols] = s
                    if b:
                        Xk[b * m:(b + 1) * m, cols[b - 1]] += d[:, b - 1]
                F = np.stack([np.asarray(h.fn(Xk, Pk), dtype=float).reshape(k + 1, m)
                              for h in self.hold], axis=-1)  # (k+1, m, k)
                r = F[0] - tg
                done = np.all(np.abs(r) <= tol, axis=1)
                if done.all():
                    break
                J = np.transpose((F[1:] - F[0][None]) / d.T[:, :, None], (1, 2, 0))  # (m, k, k)
                step = np.full((m, k), np.nan)
                good = np.all(np.isfinite(J), axis=(1, 2)) & np.all(np.isfinite(r), axis=1)
                good &= np.abs(np.linalg.det(np.where(good[:, None, None], J, 1.0))) > 0
                if good.any():
                    step[good] = np.linalg.solve(J[good], r[good][..., None])[..., 0]
                new = s - step
                for j, (lo, hi) in enumerate(bnds):
                    if math.isfinite(lo):
                        new[:, j] = np.where(new[:, j] <= lo, 0.5 * (s[:, j] + lo), new[:, j])
                    if math.isfinite(hi):
                        new[:, j] = np.where(new[:, j] >= hi, 0.5 * (s[:, j] + hi), new[:, j])
                stop = done | ~np.all(np.isfinite(new), axis=1)
                s = np.where(stop[:, None], s, new)
                if stop.all():
                    break
        Xs[:, cols] = s
        X[rows] = Xs
        names = ", ".join(f"`{h.name}`" for h in self.hold)
        coords = ", ".join(f"`{h.solve_for}`" for h in self.hold)
        for i in np.flatnonzero(~done):
            g = rows[i]
            status[g] = LEFT_DOMAIN
            msgs[g] = (f"cannot hold {names} together: no {coords} reach them (Newton from "
                       f"{np.array2string(s0[i], precision=6)} ended at "
                       f"{np.array2string(s[i], precision=6)}, off by "
                       f"{np.array2string(r[i], precision=3)})")

    def _solve_hold(self, X, P, j, target, ok, status, msgs):
        h = self.hold[j]
        c = self._hold_idx[j]
        lo, hi = self._hold_bounds(j)
        if ok.all():  # the common case: every row, no copies
            rows, Xs, Ps, tg = None, X, P, target
        else:
            rows = np.flatnonzero(ok)
            if rows.size == 0:
                return
            Xs, Ps, tg = X[rows], P[rows], target[rows]
        s0 = Xs[:, c].copy()
        quad = self._quadratic_hold(h, c, Xs, Ps, s0, tg, lo, hi)
        if quad is not None and quad[1].all():
            Xs[:, c] = quad[0]
            if rows is not None:
                X[rows] = Xs
            return
        if quad is not None and quad[2].any():  # quadratic with no root inside the bounds
            if rows is None:
                rows = np.arange(X.shape[0])
            for i in np.flatnonzero(quad[2]):
                g = rows[i]
                status[g] = LEFT_DOMAIN
                msgs[g] = (f"cannot hold `{h.name}` at {tg[i]:.10g}: no `{h.solve_for}` in "
                           f"({lo:g}, {hi:g}) reaches it (the quantity is quadratic in "
                           f"`{h.solve_for}` and has no root there)")
            keep = ~quad[2]
            if not keep.any():
                return
            ok2 = ok.copy()
            ok2[rows[quad[2]]] = False
            return self._solve_hold(X, P, j, target, ok2, status, msgs)
        if rows is None:
            rows = np.arange(X.shape[0])
            Xs = X[rows]
        s = s0.copy() if quad is None else quad[0]
        tol = h.tol * np.maximum(1.0, np.abs(tg))
        done = np.zeros(rows.size, dtype=bool)
        r = np.full(rows.size, np.nan)
        m = rows.size
        fin_lo, fin_hi = math.isfinite(lo), math.isfinite(hi)
        X2 = np.concatenate([Xs, Xs])
        P2 = np.concatenate([Ps, Ps])
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for _ in range(h.max_iter):
                # the quantity and its forward difference in one call: rows [s, s + d]
                d = 1e-7 * np.maximum(1.0, np.abs(s))
                X2[:m, c] = s
                X2[m:, c] = s + d
                both = np.asarray(h.fn(X2, P2), dtype=float).reshape(-1)
                r = both[:m] - tg
                done = np.abs(r) <= tol  # False for NaN
                if done.all():
                    break
                new = s - r * d / (both[m:] - both[:m])
                bad = ~np.isfinite(new)
                # stay inside the open interval: go halfway to a bound the step would cross
                if fin_lo:
                    new = np.where(new <= lo, 0.5 * (s + lo), new)
                if fin_hi:
                    new = np.where(new >= hi, 0.5 * (s + hi), new)
                stop = done | bad
                s = np.where(stop, s, new)
                if stop.all():
                    break
        Xs[:, c] = s
        X[rows] = Xs
        for i in np.flatnonzero(~done):
            g = rows[i]
            status[g] = LEFT_DOMAIN
            msgs[g] = (f"cannot hold `{h.name}` at {tg[i]:.10g}: no `{h.solve_for}` in "
                       f"({lo:g}, {hi:g}) reaches it (Newton from {s0[i]:.6g} ended at "
                       f"{s[i]:.6g}, off by {r[i]:.3g})")

    @staticmethod
    def _quadratic_hold(h, c, Xs, Ps, s, tg, lo, hi):
        """The held coordinate in closed form where the quantity is quadratic in it.

        One call of the hold function at ``s + d (-1, 0, 1, 2)`` (``d = 1e-2 max(1, |s|)``):
        where the third difference vanishes to rounding the quantity is a quadratic in the
        coordinate (an energy in a speed), and the root of ``f + f' D + f'' D^2 / 2 = target``
        nearest to ``s`` is exact; it is taken where it lies within ``8 d`` and inside the
        bounds. Returns ``(s, done, none)`` (``none``: quadratic rows with no root inside the
        bounds, which no iteration could reach; the other rows unchanged, for the Newton
        iteration), or None when no row qualifies.
        """
        m = s.size
        d = 1e-2 * np.maximum(1.0, np.abs(s))
        X4 = np.concatenate((Xs, Xs, Xs, Xs))
        X4[:, c] = (s + d * _QUAD_NODES[:, None]).reshape(-1)
        f = np.asarray(h.fn(X4, np.concatenate((Ps, Ps, Ps, Ps))), dtype=float).reshape(4, m)
        if not np.isfinite(f).all():
            return None
        fm, f0, f1, f2 = f
        third = f2 - 3.0 * f1 + 3.0 * f0 - fm
        quad = np.abs(third) <= _QUAD_TOL * np.abs(f).max(axis=0)
        if not quad.any():
            return None
        g1 = (f1 - fm) / (2.0 * d)
        g2 = (f1 - 2.0 * f0 + fm) / (d * d)
        r = f0 - tg
        disc = g1 * g1 - 2.0 * g2 * r
        # the root of smaller modulus, in the stable form -2 r / (g1 + sign(g1) sqrt(disc))
        den = g1 + np.copysign(np.sqrt(np.abs(disc)), g1)
        nz = den != 0.0
        step = -2.0 * r / np.where(nz, den, np.inf)
        new = s + step
        inside = (new > lo) & (new < hi)
        ok = quad & (disc >= 0.0) & nz & (np.abs(step) <= 8.0 * d) & inside
        if ok.all():  # the common case: every row has its root (nothing can be `none`)
            return new, ok, ~ok
        # quadratic and no real root, or both roots outside the bounds: nothing can reach it
        # the other root: -den / g2 (den = g1 + sign(g1) sqrt(disc))
        g2nz = g2 != 0.0
        far = s - den / np.where(g2nz, g2, np.nan)
        none = quad & ((disc < 0.0) | (g2nz & ~inside & ~((far > lo) & (far < hi))))
        if not (ok.any() or none.any()):
            return None
        return np.where(ok, new, s), ok, none & ~ok

    def reduce(self, X) -> np.ndarray:
        """The reduced coordinates of full states, ``(B, n_reduced)``."""
        return np.asarray(X, dtype=float)[:, self._red_idx]

    def in_bounds(self, Z) -> np.ndarray:
        """Whether each row of `Z` is inside `bounds`, ``(B,)`` bool (NaN is outside)."""
        if self._unbounded:
            return ~np.isnan(Z).any(axis=1)
        return np.all((Z > self._lo) & (Z < self._hi), axis=1)

    def _call_stride(self, X, P):
        out = self.stride(X, P)
        try:
            X_next, period, status = out
        except (TypeError, ValueError):
            raise GaitError("`stride` must return (X_next, period, status), got "
                            f"{type(out).__name__}") from None
        B = X.shape[0]
        # copies: a stride may return views of its own buffers, overwritten by its next call
        X_next = np.array(X_next, dtype=float)
        period = np.array(period, dtype=float).reshape(-1)
        status = np.asarray(status).reshape(-1)
        if X_next.shape != X.shape or period.shape != (B,) or status.shape != (B,):
            raise GaitError(f"`stride` returned X_next {X_next.shape}, period {period.shape}, "
                            f"status {status.shape} for {B} strides of {X.shape[1]} states: "
                            f"expected ({B}, {X.shape[1]}), ({B},), ({B},)")
        return X_next, period, status.astype(np.int64)

    def evaluate(self, Z, P=None, *, targets=None, start=None) -> Evaluation:
        """The map at every row of `Z` (shape ``(B, n_reduced)``): one call of the stride.

        `targets` and `start` are passed to :meth:`assemble`.
        """
        Z = np.asarray(Z, dtype=float)
        if Z.ndim == 1:
            Z = Z[None, :]
        if Z.ndim != 2 or Z.shape[1] != self.n_reduced:
            raise GaitError(f"reduced coordinates must have shape (B, {self.n_reduced}) for "
                            f"{list(self._reduced)}, got {Z.shape}")
        B = Z.shape[0]
        P = self.param_rows(P, B)
        X, status, msgs = self.assemble(Z, P, targets, start)
        if not status.any():  # every row assembled: one stride call on all, no gathers
            go = None
            xn, per, st = self._call_stride(X, P)
            if not ((st != 0).any() or not np.isfinite(per).all() or not np.isfinite(xn).all()):
                return Evaluation(Z, xn[:, self._red_idx], X, xn, per, status, st,
                                  tuple(msgs))
        else:
            go = np.flatnonzero(status == OK)
        X_next = np.full_like(X, np.nan)
        period = np.full(B, np.nan)
        sstat = np.zeros(B, dtype=np.int64)
        if go is None or go.size:
            if go is None:
                go = np.arange(B)
            else:
                xn, per, st = self._call_stride(X[go], P[go])
            X_next[go], period[go], sstat[go] = xn, per, st
            nonfinite = ~(np.all(np.isfinite(xn), axis=1) & np.isfinite(per))
            for k in np.flatnonzero((st != 0) | nonfinite):
                g = go[k]
                status[g] = STRIDE_FAILED
                msgs[g] = (f"stride failed: {self.message(st[k])} (status {int(st[k])})"
                           if st[k] != 0 else
                           "stride returned a non-finite state or period with status 0")
        bad = status != OK
        X_next[bad] = np.nan
        period[bad] = np.nan
        return Evaluation(Z, self.reduce(X_next), X, X_next, period, status, sstat, tuple(msgs))

    def fd_steps(self, Z) -> np.ndarray:
        """The central-difference steps, ``h_j = fd_step * max(|z_j|, scale_j)``, ``(B, n)``."""
        return self._rel * np.maximum(np.abs(Z), self._scale)

    def evaluate_with_jacobian(self, Z, P=None, *, steps=None, finite_differences: bool = False,
                               targets=None, start=None) -> JacobianEvaluation:
        """The map and ``DP`` at every row of `Z`: ``2 n_reduced + 1`` strides per row in one call
        (or one call of `jacobian` when given and `finite_differences` is false).

        `steps` (``(B, n_reduced)``) overrides the central-difference steps :meth:`fd_steps`;
        `targets` and `start` (per row of `Z`) are passed to :meth:`assemble`.
        """
        return _jac.evaluate_with_jacobian(self, Z, P, steps=steps,
                                           finite_differences=finite_differences,
                                           targets=targets, start=start)

    def conserved_gradients(self, Z, P) -> dict:
        """The gradient of every conserved quantity with respect to the reduced coordinates
        (through `assemble`, so held coordinates follow), ``name -> (B, n_reduced)``."""
        return _jac.conserved_gradients(self, Z, P)

    def __repr__(self) -> str:
        parts = [f"reduced={list(self._reduced)}"]
        if self.section:
            parts.append(f"section={self.section}")
        if self.ignore:
            parts.append(f"ignore={list(self.ignore)}")
        if self.hold:
            parts.append("hold=[" + ", ".join(f"{h.name} via {h.solve_for}" for h in self.hold)
                         + "]")
        if self.conserved:
            parts.append(f"conserved={list(self.conserved)}")
        if self.param_names:
            parts.append("params={" + ", ".join(f"{k}={v:g}" for k, v in
                                                zip(self.param_names, self.params)) + "}")
        return "ReturnMap(" + ", ".join(parts) + ")"


def _replace(rmap: ReturnMap, **changes) -> ReturnMap:
    kw = {f: getattr(rmap, f) for f in ("stride", "state_names", "x_ref", "section", "ignore",
                                         "hold", "conserved", "param_names", "params",
                                         "messages", "stride_tol", "fd_step", "scale", "bounds",
                                         "jacobian", "multiplier_jacobian")}
    kw.update(changes)
    return ReturnMap(**kw)
