"""Step 2 of the two-step simplification: ranking bonds by their energy trajectories.

From the power ``P_b(t) = e_b(t) f_b(t)`` of each analysed bond b (Ersal, Fathy
and Stein 2009, as used by Ragusila and Emami 2014)::

    E_b(t) = integral_0^t |P_b| dt        (trapezoid rule on the output grid;
                                           signed=True integrates P_b itself)
    E = U S V^T                           (thin SVD of E, shape (n_t, n_bonds))
    I_b = sum_i s_i^2 |V_bi|              (importance of bond b)
    I <- I / max(I)                       (normalised: the most important bond has 1)

The bonds sorted by decreasing importance fall into stages: a new stage starts
after position j wherever ``I_(j) / I_(j+1) > r`` (default r = 1.5). Bonds of
the first stages carry the meaningful dynamics; the rest may be removed
(:func:`reduction.reduce.reduce_graph`).

The importance is invariant to the order of the bonds (a permutation of the
columns of E permutes the rows of V) and to a common scale of all energies
(it multiplies every s_i^2 by the same factor, removed by the normalisation).

:func:`activity_index` gives a second opinion, the activity index of MORA
(Louca, Stein, Hulbert): ``A_b = integral |P_b| dt`` over the whole horizon,
as a fraction of the total activity, with the cumulative-activity threshold
(keep the most active bonds until their share reaches, e.g., 99 %).

References
----------
T. Ersal, H.K. Fathy, J.L. Stein, "Realization-preserving structure and order
reduction of nonlinear energetic system models using energy trajectory
correlations", J. Dyn. Sys. Meas. Control 131(3) 031004, 2009.
L.S. Louca, J.L. Stein, G.M. Hulbert, "A physical-based model reduction metric
with an application to vehicle dynamics", 1998 (MORA, the activity index).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bondgraph.graph import sanitize

from .errors import ReductionError

__all__ = ["energy_trajectories", "rank_by_energy", "EnergyRanking", "stages_of",
           "activity_index", "ActivityRanking", "power_matrix"]


def _check_tp(t, P, names):
    t = np.asarray(t, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise ReductionError("`t` must be a 1-dimensional array of at least 2 times")
    if np.any(np.diff(t) <= 0):
        raise ReductionError("`t` must be strictly increasing")
    if P.ndim == 1:
        P = P[:, None]
    if P.ndim != 2 or P.shape[0] != t.size:
        raise ReductionError(f"`P` has shape {P.shape}; expected ({t.size}, n_bonds) for {t.size} times")
    names = tuple(str(n) for n in names)
    if len(names) != P.shape[1]:
        raise ReductionError(f"{len(names)} bond names for {P.shape[1]} columns of `P`")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ReductionError(f"duplicate bond names {dup}")
    if not np.all(np.isfinite(P)):
        bad = [names[j] for j in range(P.shape[1]) if not np.all(np.isfinite(P[:, j]))]
        raise ReductionError(f"`P` has non-finite values in the bonds {bad}; rank a successful run")
    return t, P, names


def _select(P, names, bonds):
    if bonds is None:
        return P, names
    bonds = (bonds,) if isinstance(bonds, str) else tuple(bonds)
    idx = {n: j for j, n in enumerate(names)}
    idx.update({sanitize(n): j for j, n in enumerate(names)})
    missing = [b for b in bonds if b not in idx and sanitize(b) not in idx]
    if missing:
        raise ReductionError(f"`bonds`: no bond {missing} among {list(names)}")
    cols = [idx.get(b, idx.get(sanitize(b))) for b in bonds]
    return P[:, cols], tuple(names[j] for j in cols)


def energy_trajectories(t, P, signed: bool = False) -> np.ndarray:
    """``E[k, b] = integral_0^{t_k} |P_b| dt`` by the trapezoid rule (``P_b`` if `signed`).

    Parameters
    ----------
    t : ndarray, shape (n_t,)
    P : ndarray, shape (n_t, n_bonds)

    Returns
    -------
    ndarray, shape (n_t, n_bonds), with ``E[0] = 0``.
    """
    t = np.asarray(t, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    if P.ndim == 1:
        P = P[:, None]
    Q = P if signed else np.abs(P)
    E = np.zeros_like(Q)
    # E_k = E_{k-1} + (t_k - t_{k-1}) (Q_k + Q_{k-1}) / 2
    E[1:] = np.cumsum(0.5 * np.diff(t)[:, None] * (Q[1:] + Q[:-1]), axis=0)
    return E


def stages_of(sorted_importance, r: float = 1.5) -> tuple[np.ndarray, tuple]:
    """Stage numbers (1, 2, ...) of decreasingly sorted importances, and stage starts.

    A new stage starts at position j + 1 wherever ``I_(j) / I_(j+1) > r``; a
    zero after a positive value is an infinite ratio (new stage), 0/0 is not.

    Returns
    -------
    stage : ndarray of int, shape (n,)
    boundaries : tuple of int
        Sorted positions where each stage starts (the first is 0).
    """
    v = np.asarray(sorted_importance, dtype=np.float64)
    if v.ndim != 1:
        raise ReductionError("`sorted_importance` must be 1-dimensional")
    if np.any(np.diff(v) > 0):
        raise ReductionError("`sorted_importance` must be sorted in decreasing order")
    if not r >= 1.0:
        raise ReductionError(f"`r` must be >= 1 (a ratio of sorted importances); got {r!r}")
    stage = np.ones(v.size, dtype=np.int64)
    starts = [0] if v.size else []
    s = 1
    for j in range(v.size - 1):
        a, b = v[j], v[j + 1]
        new = (a > 0 and b <= 0) or (b > 0 and a / b > r)
        if new:
            s += 1
            starts.append(j + 1)
        stage[j + 1] = s
    return stage, tuple(starts)


@dataclass(frozen=True, repr=False)
class EnergyRanking:
    """Bonds ranked by energy-trajectory importance (see the module docstring).

    Attributes
    ----------
    bonds : tuple of str
        The analysed bonds, in the order given.
    importance : ndarray, shape (n_bonds,)
        Normalised importance per bond (max 1), in the order of `bonds`.
    order : tuple of str
        Bonds by decreasing importance (ties by name).
    sorted_importance : ndarray, shape (n_bonds,)
    stage : dict of str -> int
        Stage of each bond (1 = most important).
    boundaries : tuple of int
        Positions in `order` where each stage starts.
    ratios : ndarray, shape (n_bonds - 1,)
        ``I_(j) / I_(j+1)`` (inf after a zero).
    singular_values : ndarray
    r : float
    signed : bool
    final_energy : ndarray, shape (n_bonds,)
        ``E_b(t_end)`` per bond (order of `bonds`).
    """

    bonds: tuple
    importance: np.ndarray
    order: tuple
    sorted_importance: np.ndarray
    stage: dict
    boundaries: tuple
    ratios: np.ndarray
    singular_values: np.ndarray
    r: float
    signed: bool
    final_energy: np.ndarray

    @property
    def n_stages(self) -> int:
        return len(self.boundaries)

    def stages(self) -> list[tuple]:
        """The bonds of each stage, most important stage first."""
        b = list(self.boundaries) + [len(self.order)]
        return [tuple(self.order[b[k]:b[k + 1]]) for k in range(len(self.boundaries))]

    def kept(self, n_stages: int) -> tuple:
        """The bonds of the first `n_stages` stages, by decreasing importance."""
        if n_stages < 0:
            raise ReductionError(f"`n_stages` must be >= 0; got {n_stages}")
        return tuple(b for b in self.order if self.stage[b] <= n_stages)

    def removed(self, n_stages: int) -> tuple:
        """The bonds outside the first `n_stages` stages (to be reduced)."""
        keep = set(self.kept(n_stages))
        return tuple(b for b in self.order if b not in keep)

    def __repr__(self) -> str:
        lines = [f"EnergyRanking({len(self.bonds)} bonds, {self.n_stages} stages at r = {self.r}, "
                 f"{'signed' if self.signed else 'absolute'} energies, "
                 f"singular values {np.array2string(self.singular_values[:4], precision=3)}"
                 f"{' ...' if self.singular_values.size > 4 else ''})"]
        for j, b in enumerate(self.order):
            lines.append(f"  stage {self.stage[b]:>2}  I = {self.sorted_importance[j]:.4g}  {b}")
        return "\n".join(lines)


def rank_by_energy(t, P, bond_names, r: float = 1.5, signed: bool = False,
                   bonds=None) -> EnergyRanking:
    """Rank bonds by the SVD of their energy trajectories and split them into stages.

    Parameters
    ----------
    t : ndarray, shape (n_t,)
    P : ndarray, shape (n_t, n_bonds)
        Power of each bond (``P_<bond>`` outputs; see :func:`power_matrix`).
    bond_names : sequence of str, length n_bonds
    r : float
        Stage cut-off ratio (> 1).
    signed : bool
        Integrate ``P_b`` instead of ``|P_b|``.
    bonds : sequence of str, optional
        Analyse only these bonds (default: all).

    Returns
    -------
    EnergyRanking

    Examples
    --------
    >>> t = np.linspace(0, 1, 11)
    >>> rk = rank_by_energy(t, np.c_[np.ones(11), 0.01 * np.ones(11)], ["big", "small"])
    >>> rk.order, rk.stage["small"]
    (('big', 'small'), 2)
    """
    t, P, names = _check_tp(t, P, bond_names)
    P, names = _select(P, names, bonds)
    E = energy_trajectories(t, P, signed=signed)
    _, s, Vt = np.linalg.svd(E, full_matrices=False)
    # I_b = sum_i s_i^2 |V_bi|
    imp = np.abs(Vt.T) @ (s ** 2)
    top = imp.max() if imp.size else 0.0
    imp = imp / top if top > 0 else np.zeros_like(imp)
    perm = sorted(range(len(names)), key=lambda j: (-imp[j], names[j]))
    order = tuple(names[j] for j in perm)
    simp = imp[perm]
    stage, bounds = stages_of(simp, r)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(simp[1:] > 0, simp[:-1] / np.where(simp[1:] > 0, simp[1:], 1.0),
                          np.where(simp[:-1] > 0, np.inf, 1.0))
    return EnergyRanking(
        bonds=names, importance=imp, order=order, sorted_importance=simp,
        stage={b: int(stage[j]) for j, b in enumerate(order)}, boundaries=bounds,
        ratios=ratios, singular_values=s, r=float(r), signed=bool(signed),
        final_energy=E[-1].copy())


@dataclass(frozen=True, repr=False)
class ActivityRanking:
    """MORA activity index of bonds.

    Attributes
    ----------
    bonds : tuple of str
        In the order given.
    activity : ndarray, shape (n_bonds,)
        ``A_b = integral |P_b| dt`` (energy units), order of `bonds`.
    index : ndarray, shape (n_bonds,)
        ``A_b / sum A`` (fractions summing to 1), order of `bonds`.
    order : tuple of str
        By decreasing activity.
    cumulative : ndarray, shape (n_bonds,)
        Cumulative share along `order`.
    threshold : float
    kept_bonds : tuple of str
        The fewest most-active bonds whose cumulative share reaches `threshold`.
    """

    bonds: tuple
    activity: np.ndarray
    index: np.ndarray
    order: tuple
    cumulative: np.ndarray
    threshold: float
    kept_bonds: tuple

    def kept(self, threshold: float | None = None) -> tuple:
        """The most active bonds whose cumulative activity share reaches `threshold`."""
        th = self.threshold if threshold is None else float(threshold)
        if not 0.0 <= th <= 1.0:
            raise ReductionError(f"`threshold` must be in [0, 1]; got {th!r}")
        if th <= 0 or not len(self.order):
            return ()
        k = int(np.searchsorted(self.cumulative, th * (1 - 1e-12), side="left")) + 1
        return tuple(self.order[:min(k, len(self.order))])

    def removed(self, threshold: float | None = None) -> tuple:
        keep = set(self.kept(threshold))
        return tuple(b for b in self.order if b not in keep)

    def __repr__(self) -> str:
        share = {b: self.index[j] for j, b in enumerate(self.bonds)}
        lines = [f"ActivityRanking({len(self.bonds)} bonds, threshold {self.threshold:.3g} keeps "
                 f"{len(self.kept_bonds)})"]
        for j, b in enumerate(self.order):
            lines.append(f"  {share[b]:8.4%}  cum {self.cumulative[j]:8.4%}  {b}")
        return "\n".join(lines)


def activity_index(t, P, names, threshold: float = 0.99, bonds=None) -> ActivityRanking:
    """MORA activity index ``A_b = integral |P_b| dt``, ranked and normalised to shares.

    Parameters
    ----------
    t : ndarray, shape (n_t,)
    P : ndarray, shape (n_t, n_bonds)
    names : sequence of str
    threshold : float
        Cumulative-activity share to keep (Louca, Stein and Hulbert use e.g. 0.99).
    bonds : sequence of str, optional
        Analyse only these bonds.

    Returns
    -------
    ActivityRanking
    """
    t, P, names = _check_tp(t, P, names)
    P, names = _select(P, names, bonds)
    A = energy_trajectories(t, P, signed=False)[-1]
    total = float(A.sum())
    idx = A / total if total > 0 else np.zeros_like(A)
    perm = sorted(range(len(names)), key=lambda j: (-A[j], names[j]))
    cum = np.cumsum(idx[perm])
    res = ActivityRanking(bonds=names, activity=A, index=idx, order=tuple(names[j] for j in perm),
                          cumulative=cum, threshold=float(threshold), kept_bonds=())
    kept = res.kept(threshold)
    return ActivityRanking(bonds=names, activity=A, index=idx, order=res.order, cumulative=cum,
                           threshold=float(threshold), kept_bonds=kept)


def power_matrix(result, system_or_model, bonds=None, run: int | None = None):
    """The bond powers ``P_<bond>`` of a simulation, ready for :func:`rank_by_energy`.

    Parameters
    ----------
    result : codegen.SimulationResult or codegen.BatchResult
        Simulated with ``outputs=True``. For a batch, give `run`.
    system_or_model : bondgraph.DerivedSystem or codegen.CompiledModel
        Names the bonds: a derived system gives the bond names as declared
        (``thigh.J``); a compiled model only knows the identifier-safe ones
        (``thigh_J``).
    bonds : sequence of str, optional
        Bonds to pick (default: every bond).
    run : int, optional
        Which run of a batch result.

    Returns
    -------
    t : ndarray, shape (n_out,)
    P : ndarray, shape (n_out, n_bonds)
    names : tuple of str

    Examples
    --------
    >>> t, P, names = power_matrix(res, system)        # doctest: +SKIP
    >>> ranking = rank_by_energy(t, P, names)           # doctest: +SKIP
    """
    if hasattr(result, "n_out") and hasattr(result, "run"):
        if run is None:
            raise ReductionError("`result` is a batch: give `run`, the index of the run to use")
        result = result.run(int(run))
    if getattr(result, "y", None) is None:
        raise ReductionError("`result` has no outputs: simulate with outputs=True")
    out_names = tuple(result.output_names)
    if hasattr(system_or_model, "bonds") and hasattr(system_or_model, "outputs"):
        all_bonds = tuple(b["name"] for b in system_or_model.bonds)
    elif hasattr(system_or_model, "output_names"):
        all_bonds = tuple(n[2:] for n in system_or_model.output_names if n.startswith("P_"))
    else:
        raise ReductionError("`system_or_model` must be a DerivedSystem or a CompiledModel")
    if bonds is None:
        chosen = all_bonds
    else:
        chosen = (bonds,) if isinstance(bonds, str) else tuple(bonds)
        known = set(all_bonds) | {sanitize(b) for b in all_bonds}
        missing = [b for b in chosen if b not in known]
        if missing:
            raise ReductionError(f"`bonds`: no bond {missing}; bonds are {list(all_bonds)}")
    col = {n: j for j, n in enumerate(out_names)}
    cols = []
    for b in chosen:
        key = f"P_{sanitize(b)}"
        if key not in col:
            raise ReductionError(f"output {key!r} of bond {b!r} is not among the result's outputs")
        cols.append(col[key])
    k = len(result.t)
    return np.asarray(result.t, dtype=float).copy(), np.asarray(result.y[:k][:, cols]), chosen
