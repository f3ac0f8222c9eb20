"""Fitting a model's parameters to a target: least squares with the compiled sensitivities.

The target is a table of times ``t`` and columns named after the model's states
or outputs: a CSV file (``t`` and any state/output columns, a header row), a
dict of arrays, or another model's :class:`~bondleg.runs.Run` (its states and
outputs matched by name). The fitted model runs from the phase's start to the
last target time; the residuals are::

    r[k, c] = (z_c(t_k; theta) - target_c(t_k)) / sigma_c

for every target time ``t_k`` and column ``c`` (``sigma_c``: the column's
noise scale, 1 unless given), minimised by ``scipy.optimize.least_squares``
(trust-region reflective, within the bounds) with the Jacobian
``dr/dtheta = (dz_c/dtheta) / sigma_c`` from the forward sensitivities
(:meth:`Model.sensitivities`: states, and outputs through their Jacobian). A
trial point whose run fails or ends early gets large residuals on the rows it
misses, so the step is refused.

The standard errors are those of the linearised problem at the solution,
``sqrt(diag((J^T J)^-1) s^2)`` with ``s^2 = 2 cost / (m - k)`` (``m``
residuals, ``k`` parameters): the noise level estimated from the residuals.
The conditioning is the 2-norm condition number of ``J`` with its columns
scaled by the parameter values (relative changes), and the correlation matrix
of the estimates.

Parameters whose defaults are expressions of others (derived defaults, such as a
slender link's inertia ``J = m l^2 / 12``) follow the fitted parameters as they do
under ``--set``: fitting ``m`` moves ``J`` with it, and the Jacobian is the total
derivative (the sensitivities to ``J`` times ``dJ/dm``, the latter by central
differences of the default expression). A derived parameter given a value (by the
parameter set or ``--set``) is held at it.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bondgraph.errors import ModelError

__all__ = ["FitResult", "fit", "read_target", "parse_fit_spec"]

#: The residual given to a row a failed or short run does not reach (times sigma-scaled).
PENALTY = 1e6


@dataclass
class FitResult:
    """A fit (see the module docstring).

    Attributes
    ----------
    params, stderr, initial : dict of str -> float
    bounds : dict of str -> (float, float)
    cost : float
        ``0.5 sum r^2`` at the solution (scipy's).
    rms : float
        ``sqrt(sum r^2 / m)``.
    n_evals, n_jac : int
        Runs of the model (residuals) and sensitivity runs (Jacobians).
    condition : float
    correlation : ndarray (k, k)
    columns : tuple of str
    n_points : int
        Target times.
    success : bool
    message : str
    """

    model: str
    phase: str
    params: dict
    stderr: dict
    initial: dict
    bounds: dict
    cost: float
    rms: float
    n_evals: int
    n_jac: int
    condition: float
    correlation: np.ndarray
    columns: tuple
    n_points: int
    success: bool
    message: str
    sigma: dict = field(default_factory=dict)
    follow: tuple = ()

    def to_dict(self) -> dict:
        """The JSON form (``bondleg fit --out fit.json``)."""
        def num(v):
            return float(v) if math.isfinite(float(v)) else None

        return {"model": self.model, "phase": self.phase,
                "params": {k: float(v) for k, v in self.params.items()},
                "stderr": {k: num(v) for k, v in self.stderr.items()},
                "initial": {k: float(v) for k, v in self.initial.items()},
                "bounds": {k: [num(a), num(b)] for k, (a, b) in self.bounds.items()},
                "cost": float(self.cost), "rms": float(self.rms), "n_evals": int(self.n_evals),
                "n_jac": int(self.n_jac), "condition": num(self.condition),
                "correlation": [[num(v) for v in row] for row in self.correlation],
                "columns": list(self.columns), "sigma": dict(self.sigma),
                "n_points": int(self.n_points), "success": bool(self.success),
                "message": self.message, "follow": list(self.follow)}

    def to_text(self) -> str:
        lines = [f"fit of {self.model}, phase {self.phase}: {self.message} ({self.n_evals} runs, "
                 f"{self.n_jac} sensitivity run{'' if self.n_jac == 1 else 's'}; {self.n_points} times x "
                 f"{len(self.columns)} columns: {', '.join(self.columns)})"]
        lines.append(f"  {'parameter':>14s} {'value':>14s} {'std. error':>12s} {'initial':>12s}")
        for k, v in self.params.items():
            lines.append(f"  {k:>14s} {v:14.8g} {self.stderr[k]:12.4g} {self.initial[k]:12.6g}")
        if self.follow:
            lines.append(f"  derived parameters following the fitted ones: "
                         f"{', '.join(self.follow)}")
        lines.append(f"cost {self.cost:.6g} (0.5 sum r^2), rms residual {self.rms:.4g}, "
                     f"condition number {self.condition:.3g}")
        return "\n".join(lines) + "\n"


def parse_fit_spec(items) -> dict:
    """``["k", "b=0.1:2", "m=:5"]`` (or a dict name -> (lo, hi) or None) -> ``{name: (lo, hi)}``
    (``-inf``/``inf`` where open)."""
    from .commands._common import number

    if isinstance(items, dict):
        out = {}
        for k, v in items.items():
            lo, hi = (-math.inf, math.inf) if v is None else (float(v[0]), float(v[1]))
            out[str(k)] = (lo, hi)
        items = []
    else:
        out = {}
        if isinstance(items, str):
            items = [items]
    for item in items:
        name, sep, rng = str(item).partition("=")
        name = name.strip()
        if not name:
            raise ModelError(f"`--fit {item}`: expected NAME or NAME=LO:HI, e.g. --fit b=0.1:2")
        if name in out:
            raise ModelError(f"`--fit`: {name!r} is given twice")
        lo, hi = -math.inf, math.inf
        if sep:
            a, colon, b = rng.partition(":")
            if not colon:
                raise ModelError(f"`--fit {item}`: bounds are LO:HI (either may be empty), "
                                 "e.g. b=0.1:2 or b=0:")
            if a.strip():
                lo = number(a, f"`--fit {item}` (lower bound)")
            if b.strip():
                hi = number(b, f"`--fit {item}` (upper bound)")
        out[name] = (lo, hi)
    for name, (lo, hi) in out.items():
        if not lo < hi:
            raise ModelError(f"`--fit {name}={lo:g}:{hi:g}`: the lower bound must be below the "
                             "upper one")
    if not out:
        raise ModelError("give the parameters to fit (`--fit NAME`, repeatable)")
    return out


def read_target(source, model=None) -> dict:
    """A target as ``{"t": (m,), column: (m,), ...}`` from a CSV path, a dict or a Run."""
    if hasattr(source, "state_names") and hasattr(source, "t"):  # a Run
        out = {"t": np.asarray(source.t, dtype=float)}
        for j, s in enumerate(source.state_names):
            out[s] = np.asarray(source.x[:, j], dtype=float)
        if getattr(source, "y", None) is not None:
            for j, s in enumerate(source.output_names):
                out.setdefault(s, np.asarray(source.y[:, j], dtype=float))
        return out
    if isinstance(source, dict):
        out = {str(k): np.asarray(v, dtype=float).reshape(-1) for k, v in source.items()}
        if "t" not in out:
            raise ModelError("the target has no `t` column")
        return out
    path = Path(source)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelError(f"`--target {source}`: no such file") from None
    except UnicodeDecodeError:
        raise ModelError(f"`--target {source}`: not a text CSV file") from None
    rows = list(csv.reader(text.splitlines()))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise ModelError(f"`--target {source}`: the file is empty; it needs a header row "
                         "(t and column names) and data rows")
    head = [h.strip() for h in rows[0]]
    if "t" not in head:
        raise ModelError(f"`--target {source}`: the header row {','.join(head)[:80]!r} has no "
                         "`t` column")
    if len(set(head)) != len(head):
        raise ModelError(f"`--target {source}`: a column name appears twice in the header")
    data = {h: [] for h in head}
    for lineno, r in enumerate(rows[1:], start=2):
        if len(r) != len(head):
            raise ModelError(f"`--target {source}`, line {lineno}: {len(r)} fields; the header "
                             f"has {len(head)}")
        for h, v in zip(head, r):
            try:
                x = float(v)
            except ValueError:
                raise ModelError(f"`--target {source}`, line {lineno}, column `{h}`: {v!r} is "
                                 "not a number") from None
            if not math.isfinite(x):
                raise ModelError(f"`--target {source}`, line {lineno}, column `{h}`: {v!r} is "
                                 "not finite")
            data[h].append(x)
        tk = data["t"][-1]
        if tk < 0:
            raise ModelError(f"`--target {source}`, line {lineno}: t = {tk:g} is negative; the "
                             "times run from the phase's start, t = 0")
        if len(data["t"]) > 1 and not tk > data["t"][-2]:
            raise ModelError(f"`--target {source}`, line {lineno}: t = {tk:g} is not after the "
                             f"previous row's t = {data['t'][-2]:g}; the rows must be in "
                             "strictly increasing time")
    if len(data["t"]) < 1:
        raise ModelError(f"`--target {source}`: no data rows")
    return {h: np.array(v) for h, v in data.items()}


def fit(model, target, fit, phase=None, params=None, *, zero=(), overrides=None, x0=None,
        initial=None, options=None, rtol=None, atol=None, method="dopri5",
        max_steps=1_000_000, sigma=None, columns=None, jacobian="sensitivities",
        max_nfev=200, xtol=1e-10, ftol=1e-10, gtol=1e-10) -> FitResult:
    """Fit the parameters `fit` of a model's phase to `target` (see the module docstring).

    Parameters
    ----------
    model : Model
    target : str or path, dict, or Run
    fit : sequence of str (``"k"``, ``"b=0.1:2"``) or dict name -> (lo, hi) or None
        The parameters and their bounds; each starts at its value in the run the other
        arguments describe.
    phase, params, zero, overrides, x0, initial, options, rtol, atol, method, max_steps
        As :meth:`Model.simulate`.
    sigma : dict, optional
        Noise scale per column (default 1).
    columns : sequence of str, optional
        The target columns to fit (default: every column that is a state or output).
    jacobian : {"sensitivities", "fd"}
        The compiled sensitivities, or scipy's finite differences (for comparison).
    max_nfev, xtol, ftol, gtol
        scipy ``least_squares`` options.

    Returns
    -------
    FitResult
    """
    from scipy.optimize import least_squares

    from .smooth import smooth_phase

    bounds = parse_fit_spec(fit)
    smooth_phase(model, phase, "a fit runs")
    tgt = read_target(target)
    cm = model.compiled()
    unknown = [k for k in bounds if k not in cm.param_index]
    if unknown:
        raise ModelError(f"`--fit {unknown[0]}`: not a parameter of model {model.name!r}; "
                         f"parameters: {', '.join(cm.param_names)}")
    T = np.asarray(tgt["t"], dtype=float)
    if T.size < 1 or not np.all(np.isfinite(T)) or np.any(np.diff(T) <= 0) or T[0] < 0:
        raise ModelError("the target's `t` must be non-negative and strictly increasing")
    known = set(cm.state_index) | set(cm.output_names)
    if columns is not None:
        cols = tuple(columns)
        for c in cols:
            if c not in tgt:
                raise ModelError(f"`--columns {c}`: the target has no column {c!r}; it has: "
                                 f"{', '.join(k for k in tgt if k != 't')}")
            if c not in known:
                raise ModelError(_not_a_column(model, cm, c, f"`--columns {c}`"))
    else:
        for c in tgt:
            if c != "t" and c not in known:
                raise ModelError(_not_a_column(model, cm, c, f"the target's column {c!r}")
                                 + "; rename or drop it, or pick the columns to fit with "
                                 "--columns")
        cols = tuple(c for c in tgt if c != "t")
    if not cols:
        raise ModelError(f"the target has no column named after a state or output of "
                         f"{model.name!r} (it has: {', '.join(c for c in tgt if c != 't')})")
    sig = {c: float((sigma or {}).get(c, 1.0)) for c in cols}
    for c, v in sig.items():
        if not (math.isfinite(v) and v > 0):
            raise ModelError(f"`sigma` of column {c!r} must be positive, got {v!r}")
    out_cols = tuple(c for c in cols if c not in cm.state_index)
    names = tuple(bounds)
    start = dict(model.values(phase, params, zero=zero, overrides=overrides))
    full = dict(zip(cm.param_names, cm.params(**start)))
    theta0 = np.array([full[k] for k in names])
    lo = np.array([bounds[k][0] for k in names])
    hi = np.array([bounds[k][1] for k in names])
    for k, v, a, b in zip(names, theta0, lo, hi):
        if not a < v < b:
            raise ModelError(f"`--fit {k}={_bound(a)}:{_bound(b)}`: the fit starts from {k} = "
                             f"{v:g}, {'on' if v in (a, b) else 'outside'} the bounds; start "
                             f"inside them with --set {k}=VALUE")
    follow, dfollow = _following(cm, start, full, names)
    t_end = float(T[-1])
    te_zero = T[0] > 0
    counters = {"evals": 0, "jac": 0}
    base_kw = dict(zero=zero, x0=x0, initial=initial, options=options, rtol=rtol, atol=atol)
    m_rows = T.size * len(cols)

    def over(theta):
        o = dict(overrides or {})
        o.update({k: float(v) for k, v in zip(names, theta)})
        return o

    def assemble(t_run, X, Y):
        r = np.full((T.size, len(cols)), PENALTY)
        k = min(len(t_run) - (1 if te_zero else 0), T.size)
        off = 1 if te_zero else 0
        for j, c in enumerate(cols):
            src = X[:, cm.state_index[c]] if c in cm.state_index else Y[:, out_cols.index(c)]
            r[:k, j] = (src[off:off + k] - tgt[c][:k]) / sig[c]
        return r.ravel()

    def run_points(theta):
        run = model.prepare(phase, params, t_end=t_end, dt=t_end, outputs=False,
                            overrides=over(theta), **base_kw)
        te = np.concatenate([[0.0], T]) if te_zero else T.copy()
        return run, te

    def fun(theta):
        counters["evals"] += 1
        run, te = run_points(theta)
        from codegen.interrupt import call

        r = call(cm.simulate, run["x0"], te, run["p"], u=run["u"], events=run["events"],
                 outputs=bool(out_cols), rtol=run["rtol"], atol=run["atol"], method=method,
                 max_steps=max_steps)
        Y = None
        if out_cols:
            Y = r.y[:, [cm.output_names.index(c) for c in out_cols]]
        return assemble(r.t, r.x, Y)

    def jac(theta):
        counters["jac"] += 1
        te = np.concatenate([[0.0], T]) if te_zero else T.copy()
        sr = model.sensitivities(phase, params, wrt=names + follow, overrides=over(theta),
                                 t_end=t_end, dt=t_end, method=method, max_steps=max_steps,
                                 outputs=out_cols or False, t_eval=te, **base_kw)
        S, dy = sr.S, sr.dy
        if follow:  # the total derivative: through the derived parameters that follow
            k = len(names)
            S = S[..., :k] + S[..., k:] @ dfollow
            if dy is not None:
                dy = dy[..., :k] + dy[..., k:] @ dfollow
        return _jac_rows(S, dy, sr, T, cols, sig, cm, te_zero, len(names))

    if jacobian == "sensitivities":
        jac_fn = jac
    elif jacobian == "fd":
        jac_fn = "2-point"
    else:
        raise ModelError(f"`jacobian` must be 'sensitivities' or 'fd', got {jacobian!r}")
    r0 = fun(theta0)
    if np.any(r0 >= PENALTY):
        raise ModelError(f"model {model.name!r}: the run at the initial parameter values does "
                         f"not reach the last target time t = {t_end:g} s; check the target's "
                         "times and the phase")
    sol = least_squares(fun, theta0, jac=jac_fn, bounds=(lo, hi), method="trf",
                        x_scale="jac", max_nfev=max_nfev, xtol=xtol, ftol=ftol, gtol=gtol)
    J = np.asarray(sol.jac, dtype=float)
    resid = np.asarray(sol.fun, dtype=float)
    dof = max(m_rows - len(names), 1)
    s2 = float(resid @ resid) / dof
    try:
        cov = np.linalg.inv(J.T @ J) * s2
    except np.linalg.LinAlgError:
        cov = np.full((len(names), len(names)), np.nan)
    se = np.sqrt(np.abs(np.diag(cov)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    scale = np.where(sol.x != 0, np.abs(sol.x), 1.0)
    sv = np.linalg.svd(J * scale, compute_uv=False) if J.size else np.array([np.nan])
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    return FitResult(model.name, model.spec.phase(phase).name,
                     dict(zip(names, map(float, sol.x))), dict(zip(names, map(float, se))),
                     dict(zip(names, map(float, theta0))),
                     {k: bounds[k] for k in names}, float(sol.cost),
                     float(math.sqrt(2 * sol.cost / max(m_rows, 1))), counters["evals"],
                     counters["jac"], cond, corr, cols, int(T.size), bool(sol.success),
                     str(sol.message), sig, follow)


def _bound(v):
    return "" if math.isinf(v) else f"{v:g}"


def _not_a_column(model, cm, c, where):
    import difflib

    close = difflib.get_close_matches(c, list(cm.state_index) + list(cm.output_names), n=3)
    return (f"{where} is not a state or output of model {model.name!r}"
            + (f" (did you mean {', '.join(close)}?)" if close else "")
            + f"; states: {', '.join(cm.state_names)}; outputs: those `bondleg simulate "
            "--outputs` writes")


def _following(cm, start, full, names):
    """The derived parameters (defaults that are expressions, not given a value) that move
    with the fitted `names`, and ``d(derived)/d(names)`` (len(follow), len(names)) by
    central differences of their default expressions."""
    derived = [k for k in cm.spec["param_default_exprs"] if k not in names and k not in start]
    if not derived:
        return (), np.zeros((0, len(names)))
    idx = [cm.param_index[k] for k in derived]
    D = np.zeros((len(derived), len(names)))
    for j, k in enumerate(names):
        h = 1e-6 * max(1.0, abs(full[k]))
        up = cm.params(**{**start, k: full[k] + h})[idx]
        dn = cm.params(**{**start, k: full[k] - h})[idx]
        D[:, j] = (up - dn) / (2 * h)
    keep = [i for i in range(len(derived)) if np.any(D[i] != 0.0)]
    return tuple(derived[i] for i in keep), D[keep]


def _jac_rows(S, dy, sr, T, cols, sig, cm, te_zero, k):
    off = 1 if te_zero else 0
    J = np.zeros((T.size, len(cols), k))
    n = min(len(sr.t) - off, T.size)
    for j, c in enumerate(cols):
        if c in cm.state_index:
            J[:n, j, :] = S[off:off + n, cm.state_index[c], :] / sig[c]
        else:
            J[:n, j, :] = dy[off:off + n, list(sr.output_names).index(c), :] / sig[c]
    return J.reshape(T.size * len(cols), k)


def write_fit(result: FitResult, path) -> None:
    """Write ``fit.json`` atomically."""
    from bondgraph.files import atomic_output

    with atomic_output(Path(path), "w") as fh:
        fh.write(json.dumps(result.to_dict(), indent=1) + "\n")
