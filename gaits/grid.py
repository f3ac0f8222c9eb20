"""Two-parameter stability maps: a fixed point and its multipliers in every cell of a grid.

Every cell ``(a_i, b_j)`` of the grid of two parameters gets a Newton from the guess; all cells
of a chunk iterate together (one call of the stride function per round for all of them, see
:func:`gaits.find_fixed_points`), and the chunks go through a ``map``-like callable::

    results = map(solve_chunk, shared, chunks)     # results[i] = solve_chunk(shared, chunks[i])

which is the signature of ``executor.map`` of the sweep executors (in-process, local worker
processes, Dask): pass ``map=executor.map``. ``solve_chunk`` is a module-level function and
``shared = (rmap, options)`` is sent once per worker, so the return map (its stride function,
hold functions and messages) must pickle for worker processes. The default runs the chunks here
one after the other (:func:`serial_map`).

Neighbour passes
----------------
A fixed point found from one guess need not be the stable one (the spring-mass runner has up to
three). After the first pass, every cell that is not stable is tried again from the fixed point
of each neighbour (4-neighbourhood) that ranks better (stable before converged before failed);
the new result replaces the old one if it ranks better. Passes repeat until nothing improves
(at most ``max_passes``). So a cell reports a stable fixed point if one is reachable from the
guess or from a neighbour's, else a converged unstable one, else the failure from the guess.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import GaitError
from .newton import FixedPoint, NewtonOptions, find_fixed_points
from .returnmap import ReturnMap

__all__ = ["StabilityMap", "stability_map", "solve_chunk", "serial_map"]


def serial_map(fn, shared, chunks) -> list:
    """``[fn(shared, c) for c in chunks]`` in this process (the default `map`)."""
    return [fn(shared, c) for c in chunks]


def solve_chunk(shared, chunk) -> list:
    """Fixed points of one chunk: ``shared = (rmap, options)``, ``chunk = (P, Z0)``.

    Module-level, so that worker processes can import it by name.
    """
    rmap, options = shared
    P, Z0 = chunk
    return find_fixed_points(rmap, Z0, P, options=options)


def _rank(fp: FixedPoint) -> int:
    return 0 if fp.stable else 1 if fp.ok else 2


@dataclass(frozen=True, repr=False, eq=False)
class StabilityMap:
    """Fixed points over a grid of two parameters.

    Attributes
    ----------
    names : (str, str)
        The varied parameters: the first indexes rows, the second columns.
    values : (ndarray, ndarray)
        Their values, shapes (n1,) and (n2,).
    points : tuple of FixedPoint
        Row-major: cell ``(i, j)`` is ``points[i * n2 + j]``.
    passes : int
        Passes run (1 + neighbour passes).
    strides : int
        Strides evaluated in all.
    """

    names: tuple
    values: tuple
    points: tuple
    passes: int
    strides: int

    @property
    def shape(self) -> tuple:
        return (self.values[0].size, self.values[1].size)

    def point(self, i: int, j: int) -> FixedPoint:
        return self.points[i * self.shape[1] + j]

    def _grid(self, fn, dtype=float):
        return np.array([fn(p) for p in self.points], dtype=dtype).reshape(self.shape)

    @property
    def status(self) -> np.ndarray:
        """(n1, n2) int."""
        return self._grid(lambda p: p.status, np.int64)

    @property
    def stable(self) -> np.ndarray:
        """(n1, n2) bool."""
        return self._grid(lambda p: p.stable, bool)

    @property
    def max_multiplier(self) -> np.ndarray:
        """(n1, n2); NaN where no fixed point converged."""
        return self._grid(lambda p: p.max_multiplier)

    @property
    def period(self) -> np.ndarray:
        return self._grid(lambda p: p.period)

    def state(self, name: str) -> np.ndarray:
        """(n1, n2) values of one state at the fixed points."""
        return self._grid(lambda p: p.state[p.state_names.index(name)])

    def __repr__(self) -> str:
        n1, n2 = self.shape
        ok = int(np.sum(self.status == 0))
        st = int(np.sum(self.stable))
        return (f"StabilityMap({self.names[0]} x {self.names[1]} = {n1} x {n2}: {ok} converged, "
                f"{st} stable, {self.passes} passes, {self.strides} strides)")


def _vary(v, rmap, what):
    try:
        name, values = v
    except (TypeError, ValueError):
        raise GaitError(f"`{what}` must be (name, values), got {v!r}") from None
    rmap.param_index(name)
    vals = np.asarray(values, dtype=float).reshape(-1)
    if vals.size < 1 or not np.all(np.isfinite(vals)):
        raise GaitError(f"`{what}`: the values of `{name}` must be finite and not empty")
    return str(name), vals


def _run(map_fn, shared, P, Z, chunk_size):
    n = P.shape[0]
    chunks = [(P[a:a + chunk_size], Z[a:a + chunk_size]) for a in range(0, n, chunk_size)]
    res = map_fn(solve_chunk, shared, chunks)
    out = [fp for part in res for fp in part]
    if len(out) != n:
        raise GaitError(f"the `map` callable returned {len(out)} results for {n} cells: it must "
                        "return one result per chunk, in chunk order")
    return out


def stability_map(rmap: ReturnMap, vary1, vary2, *, params=None, guess=None,
                  map: Callable | None = None, chunk_size: int | None = None,
                  neighbours: bool = True, max_passes: int | None = None,
                  options: NewtonOptions | None = None,
                  progress: Callable[[str], None] | None = None) -> StabilityMap:
    """The fixed point, its period and multipliers, and ``stable`` over a grid of two parameters.

    Parameters
    ----------
    rmap : ReturnMap
    vary1, vary2 : (str, array_like)
        The two parameters and their values (rows, columns).
    params : array_like, shape (n_params,), optional
        The other parameters; default ``rmap.params``.
    guess : array_like, optional
        Newton's guess in every cell (default ``rmap.x_ref``).
    map : callable (fn, shared, chunks) -> list, optional
        Where chunks run, e.g. ``executor.map`` (module docstring); default here, serially.
    chunk_size : int, optional
        Cells per chunk; default all cells in one chunk with the serial map, else an eighth
        of them (at least 1).
    neighbours : bool
        Run the neighbour passes (module docstring).
    max_passes : int, optional
        Neighbour passes at most; default ``n1 + n2``.
    options : NewtonOptions, optional
    progress : callable (str), optional
        Called with a one-line summary after each pass.
    """
    n1, v1 = _vary(vary1, rmap, "vary1")
    n2, v2 = _vary(vary2, rmap, "vary2")
    if n1 == n2:
        raise GaitError(f"vary two different parameters, not `{n1}` twice")
    i1, i2 = rmap.param_index(n1), rmap.param_index(n2)
    base = rmap.param_rows(params)[0]
    N = v1.size * v2.size
    P = np.repeat(base[None, :], N, axis=0)
    P[:, i1] = np.repeat(v1, v2.size)
    P[:, i2] = np.tile(v2, v1.size)
    Z0 = rmap.guess_rows(guess, N)
    opt = options if options is not None else NewtonOptions()
    map_fn = serial_map if map is None else map
    if chunk_size is None:
        chunk_size = N if map is None else max(1, math.ceil(N / 8))
    chunk_size = int(chunk_size)
    if chunk_size < 1:
        raise GaitError(f"`chunk_size` must be at least 1, got {chunk_size}")
    shared = (rmap, opt)
    points = _run(map_fn, shared, P, Z0, chunk_size)
    strides = sum(p.strides for p in points)
    passes = 1
    if progress is not None:
        progress(f"pass 1: {sum(p.ok for p in points)} of {N} converged, "
                 f"{sum(p.stable for p in points)} stable")
    limit = (v1.size + v2.size) if max_passes is None else int(max_passes)
    tried = set()
    while neighbours and passes <= limit:
        cells, seeds = [], []
        for i in range(v1.size):
            for j in range(v2.size):
                c = i * v2.size + j
                r = _rank(points[c])
                if r == 0:
                    continue
                best = None
                for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                    a, b = i + di, j + dj
                    if not (0 <= a < v1.size and 0 <= b < v2.size):
                        continue
                    nb = points[a * v2.size + b]
                    if _rank(nb) < r and (best is None or _rank(nb) < _rank(best[1])):
                        key = (c, tuple(np.round(nb.z, 12)))
                        if key not in tried:
                            best = (key, nb)
                if best is not None:
                    tried.add(best[0])
                    cells.append(c)
                    seeds.append(best[1].z)
        if not cells:
            break
        cells = np.array(cells)
        new = _run(map_fn, shared, P[cells], np.array(seeds), chunk_size)
        strides += sum(p.strides for p in new)
        passes += 1
        better = 0
        for c, fp in zip(cells, new):
            if _rank(fp) < _rank(points[c]):
                points[c] = fp
                better += 1
        if progress is not None:
            progress(f"pass {passes}: {len(cells)} cells retried from a neighbour's fixed "
                     f"point, {better} improved")
        if not better:
            break
    return StabilityMap((n1, n2), (v1, v2), tuple(points), passes, int(strides))
