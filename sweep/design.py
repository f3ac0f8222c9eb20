"""What a sweep runs: grid axes, space-filling samples and element subsets, crossed.

A sweep's runs are the product of three designs::

    runs = grid points  x  sample points  x  element subsets
    grid:    NAME=LO:HI:N (linear), NAME=LO:HI:N:log (geometric), NAME=a,b,c
    sample:  sobol:N (scrambled, N a power of 2), lhs:N, random:N over NAME=LO:HI boxes
    subsets: every subset of a list of removable elements, by levels (subset sizes)

Run ``i`` is design point ``i // n_subsets`` with subset ``i % n_subsets``. The
parsers check their text before anything is made (counts against the
machine's memory) and raise :class:`sweep.errors.SweepError` naming the flag.
"""

from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass

import numpy as np

from .errors import SweepError

__all__ = ["Axis", "Sample", "parse_vary", "parse_range", "parse_sample", "parse_levels",
           "subsets", "points", "MAX_RUNS", "BYTES_PER_RUN", "memory_bytes"]

#: no sweep runs more than this many simulations in one go (split it)
MAX_RUNS = 50_000_000


# ------------------------------------------------------------------------------ design specs
@dataclass(frozen=True)
class Axis:
    """One grid axis: a parameter and its values."""

    name: str
    values: tuple


@dataclass(frozen=True)
class Sample:
    """A space-filling sample of parameter ranges (scipy.stats.qmc)."""

    kind: str  # "sobol", "lhs", "random"
    n: int
    ranges: tuple  # ((name, lo, hi), ...)
    seed: int = 0

    def points(self) -> np.ndarray:
        """The sample, shape (n, len(ranges)), scaled to the ranges."""
        from scipy.stats import qmc

        d = len(self.ranges)
        if self.kind == "sobol":
            u = qmc.Sobol(d, scramble=True, seed=self.seed).random_base2(int(math.log2(self.n)))
        elif self.kind == "lhs":
            u = qmc.LatinHypercube(d, seed=self.seed).random(self.n)
        else:
            u = np.random.default_rng(self.seed).random((self.n, d))
        lo = np.array([r[1] for r in self.ranges])
        hi = np.array([r[2] for r in self.ranges])
        return lo + u * (hi - lo)


def _number(text: str, what: str) -> float:
    if not text.strip().isascii():
        bad = next(ch for ch in text if not ch.isascii())
        raise SweepError(f"{what}: {text.strip()!r} is not a number: it has the non-ASCII "
                         f"character {bad!r} (U+{ord(bad):04X}); write numbers in ASCII digits")
    try:
        v = float(text)
    except ValueError:
        raise SweepError(f"{what}: {text!r} is not a number") from None
    if "_" in text:
        raise SweepError(f"{what}: {text.strip()!r} is not a plain number ('_' separators are "
                         "not accepted)")
    if not math.isfinite(v):
        raise SweepError(f"{what}: {text!r} must be finite")
    return v


def _count(text: str, what: str, name: str) -> int:
    """A count of points: ASCII digits only, 1 .. MAX_RUNS (checked before anything is made)."""
    t = text.strip()
    if not (t.isascii() and t.isdigit()):
        if t.startswith("-") and t[1:].isascii() and t[1:].isdigit():
            raise SweepError(f"{what}: {name} must be at least 1, got {t}")
        raise SweepError(f"{what}: {name} {text!r} must be a whole number (ASCII digits)")
    if len(t) > 12 or int(t) > MAX_RUNS:
        shown = t if len(t) <= 20 else t[:17] + "..."
        raise SweepError(f"{what}: {name} = {shown} is more than a sweep may run "
                         f"({MAX_RUNS:,} runs, and less when the memory is short); split it")
    n = int(t)
    if n < 1:
        raise SweepError(f"{what}: {name} must be at least 1, got {n}")
    need, mem = n * BYTES_PER_RUN, memory_bytes()
    if need > mem // 4:  # before a single value is made
        raise SweepError(f"{what}: {name} = {n:,} points would take about {need / 2**30:.3g} GiB "
                         f"at least, more than a quarter of this machine's memory "
                         f"({mem / 2**30:.3g} GiB); use fewer points or split the sweep")
    return n


#: the least memory one run of a sweep takes (its design values and its table row)
BYTES_PER_RUN = 256


def parse_vary(text: str) -> Axis:
    """``NAME=LO:HI:N`` (linear), ``NAME=LO:HI:N:log`` (geometric) or ``NAME=a,b,c``."""
    what = f"`--vary {text}`"
    name, sep, rest = text.partition("=")
    name = name.strip()
    if not sep or not name or not rest.strip():
        raise SweepError(f"{what}: expected NAME=LO:HI:N (e.g. m2=0.2:1.5:50), "
                         "NAME=LO:HI:N:log, or NAME=v1,v2,...")
    if ":" not in rest:
        items = rest.split(",")
        if len(items) > 1 and any(not v.strip() for v in items):
            raise SweepError(f"{what}: an empty item in the list (two commas, or one at an "
                             "end); give each value once, e.g. NAME=1,2,3")
        vals = tuple(_number(v.strip(), what) for v in items if v.strip())
        if not vals:
            raise SweepError(f"{what}: no values")
        if len(set(vals)) != len(vals):
            raise SweepError(f"{what}: a value is given twice")
        return Axis(name, vals)
    parts = rest.split(":")
    if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3].strip() != "log"):
        raise SweepError(f"{what}: expected NAME=LO:HI:N or NAME=LO:HI:N:log")
    lo, hi = _number(parts[0], what), _number(parts[1], what)
    n = _count(parts[2], what, "the number of values")
    if n > 1 and lo == hi:
        raise SweepError(f"{what}: the range {lo:g}:{hi:g} is empty; give LO < HI (or one "
                         "value with N = 1)")
    if len(parts) == 4:
        if lo <= 0 or hi <= 0:
            raise SweepError(f"{what}: a geometric (log) grid needs positive ends")
        return Axis(name, tuple(float(v) for v in np.geomspace(lo, hi, n)))
    return Axis(name, tuple(float(v) for v in np.linspace(lo, hi, n)))


def parse_range(text: str) -> tuple:
    """``NAME=LO:HI`` -> ``(name, lo, hi)`` with LO < HI."""
    what = f"`--range {text}`"
    name, sep, rest = text.partition("=")
    name = name.strip()
    parts = rest.split(":")
    if not sep or not name or len(parts) != 2:
        raise SweepError(f"{what}: expected NAME=LO:HI, e.g. k=1500:3000")
    lo, hi = _number(parts[0], what), _number(parts[1], what)
    if not lo < hi:
        raise SweepError(f"{what}: the range is empty; LO must be below HI")
    return name, lo, hi


def parse_sample(text: str) -> tuple:
    """``sobol:N``, ``lhs:N`` or ``random:N`` -> ``(kind, n)``."""
    what = f"`--sample {text}`"
    kind, sep, n_text = text.partition(":")
    kind = kind.strip().lower()
    if kind in ("latin", "latin-hypercube", "lh"):
        kind = "lhs"
    if not sep or kind not in ("sobol", "lhs", "random"):
        raise SweepError(f"{what}: expected sobol:N, lhs:N or random:N")
    n = _count(n_text, what, "N")
    if kind == "sobol" and n & (n - 1):
        lo = 1 << (n.bit_length() - 1)
        raise SweepError(f"{what}: Sobol' points keep their balance only in powers of 2; use "
                         f"sobol:{lo} or sobol:{2 * lo} (or lhs:{n})")
    return kind, n


def parse_levels(text: str | None, n: int) -> tuple:
    """``"0-3"``, ``"1,3"`` or ``"2"`` -> sorted levels within ``0..n`` (None: all)."""
    if text is None or not str(text).strip():
        return tuple(range(n + 1))
    out = set()
    for part in str(text).split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                if a > b:
                    raise ValueError
                out.update(range(a, b + 1))
            else:
                out.add(int(part))
        except ValueError:
            raise SweepError(f"`--levels {text}`: expected levels like 0-3 or 1,3") from None
    bad = sorted(v for v in out if not 0 <= v <= n)
    if bad:
        raise SweepError(f"`--levels {text}`: {bad} out of range; with {n} subset elements use "
                         f"0..{n}")
    return tuple(sorted(out))


def memory_bytes() -> int:
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30



def subsets(names, levels=None) -> list:
    """Every subset of `names` with a size in `levels` (default all), level by level, each
    level in ``itertools.combinations`` order; ``[()]`` without names."""
    if not names:
        return [()]
    levels = tuple(range(len(names) + 1)) if not levels else levels
    return [c for k in levels for c in itertools.combinations(names, k)]


def points(axes, sample) -> np.ndarray:
    """The grid x sample design, shape (n_points, n_axes + n_ranges): every grid point with
    every sample point (the grid's last axis fastest, then the sample)."""
    grid_pts = (np.array(list(itertools.product(*[a.values for a in axes])), dtype=float)
                if axes else np.zeros((1, 0)))
    if sample is None:
        return grid_pts
    s = sample.points()
    return np.hstack([np.repeat(grid_pts, len(s), axis=0), np.tile(s, (len(grid_pts), 1))])
