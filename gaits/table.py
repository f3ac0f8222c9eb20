"""Tables of fixed points: one row per parameter point, written as CSV.

Columns, in order::

    <varied parameters...>   the parameters varied (none for a single fixed point)
    status                   0 where the fixed point converged (gaits.errors)
    message                  empty where ok, else the reason
    fp.<state>               every state of the section state at the fixed point
    period                   time from one section crossing to the next
    max_multiplier           largest modulus among the non-trivial Floquet multipliers
    stable                   1 if every non-trivial multiplier is inside the unit circle
                             (with the stability margin), else 0
    advance.<ignored>        the advance of each ignored (cyclic) coordinate per stride
    multipliers              all multipliers, ';'-separated, largest modulus first, written
                             ``re`` or ``re+imj``; a trivial one carries its quantity in
                             brackets: ``1.0000000(energy)``
    iterations               Newton steps taken

Numbers are written with 17 significant digits (they read back bit for bit); cells of a point
that did not converge are empty, except ``status``, ``message``, ``stable`` (0) and
``iterations``.
"""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from pathlib import Path
from typing import Sequence

from .branch import Continuation
from .errors import GaitError
from .grid import StabilityMap
from .multipliers import format_multiplier
from .newton import FixedPoint
from .scan import FixedPointSet

__all__ = ["table_columns", "table_rows", "write_table"]


def _points_and_varied(result, varied):
    if isinstance(result, StabilityMap):
        return list(result.points), list(result.names) if varied is None else list(varied)
    if isinstance(result, Continuation):
        return list(result.points), [result.param] if varied is None else list(varied)
    if isinstance(result, FixedPointSet):
        return list(result.points), [] if varied is None else list(varied)
    if isinstance(result, FixedPoint):
        return [result], [] if varied is None else list(varied)
    if isinstance(result, Sequence) and all(isinstance(p, FixedPoint) for p in result):
        return list(result), [] if varied is None else list(varied)
    raise GaitError(f"cannot tabulate a {type(result).__name__}: give a StabilityMap, "
                    "Continuation, FixedPointSet, FixedPoint or a list of FixedPoint")


def _num(v) -> str:
    v = float(v)
    return "" if not math.isfinite(v) else format(v, ".17g")


def table_columns(result, varied: Sequence[str] | None = None) -> list:
    """The column names of `result`'s table (module docstring)."""
    points, varied = _points_and_varied(result, varied)
    if not points:
        raise GaitError("no fixed points to tabulate")
    p = points[0]
    for v in varied:
        if v not in p.param_names:
            raise GaitError(f"varied parameter `{v}` is not a parameter {list(p.param_names)}")
    return (list(varied) + ["status", "message"] + [f"fp.{s}" for s in p.state_names]
            + ["period", "max_multiplier", "stable"] + [f"advance.{a}" for a in p.advance]
            + ["multipliers", "iterations"])


def table_rows(result, varied: Sequence[str] | None = None) -> list:
    """The table as a list of ``{column: text}`` rows, one per point."""
    points, varied = _points_and_varied(result, varied)
    cols = table_columns(points, varied)
    rows = []
    for p in points:
        r = {c: "" for c in cols}
        for v in varied:
            r[v] = _num(p.params[p.param_names.index(v)])
        r["status"] = str(int(p.status))
        r["message"] = p.message
        r["stable"] = "1" if p.stable else "0"
        r["iterations"] = str(int(p.iterations))
        if p.ok:
            for s, x in zip(p.state_names, p.state):
                r[f"fp.{s}"] = _num(x)
            r["period"] = _num(p.period)
            r["max_multiplier"] = _num(p.max_multiplier)
            for a, d in p.advance.items():
                r[f"advance.{a}"] = _num(d)
            if p.floquet is not None:
                r["multipliers"] = ";".join(
                    format_multiplier(m, 17) + (f"({lab})" if lab else "")
                    for m, lab in zip(p.floquet.multipliers, p.floquet.labels))
        rows.append(r)
    return rows


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_table(path, result, varied: Sequence[str] | None = None) -> Path:
    """Write `result`'s table to `path` as CSV (through a temporary file, then renamed).

    Parameters
    ----------
    path : str or Path
    result : StabilityMap, Continuation, FixedPointSet, FixedPoint or list of FixedPoint
    varied : sequence of str, optional
        The parameter columns (default: those the result varied).

    Returns
    -------
    Path
    """
    path = Path(path)
    points, varied = _points_and_varied(result, varied)
    cols = table_columns(points, varied)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    w.writerows(table_rows(points, varied))
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(buf.getvalue())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
