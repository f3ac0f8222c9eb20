"""A sweep's tidy table: one row per run, as CSV and (with pyarrow) Parquet.

The CSV is what :mod:`csv` writes in its default dialect (comma, ``\\r\\n``,
quoting where a field needs it): floats as ``repr`` (they read back exactly),
NaN as an empty field, booleans and integers as digits. Columns are formatted
whole, not cell by cell, so 10^5 rows take a fraction of a second.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bondgraph.files import atomic_output, atomic_path

from .errors import SweepError

__all__ = ["write_table", "csv_text"]

_SPECIAL = (",", '"', "\r", "\n")


def _quote(s: str) -> str:
    if any(c in s for c in _SPECIAL):
        return '"' + s.replace('"', '""') + '"'
    return s


def _strings(col) -> list:
    a = np.asarray(col)
    if a.dtype.kind == "f":
        return ["" if v != v else repr(v) for v in a.astype(np.float64).tolist()]
    if a.dtype.kind in "iub":
        return [str(v) for v in a.astype(np.int64).tolist()]
    out = []
    for v in a.tolist():
        if isinstance(v, float):
            out.append("" if math.isnan(v) else repr(v))
        elif isinstance(v, bool):
            out.append(str(int(v)))
        else:
            out.append(_quote(str(v)))
    return out


def csv_text(columns: dict) -> str:
    """The table as CSV text (header row first)."""
    names = list(columns)
    cols = [_strings(columns[k]) for k in names]
    lines = [",".join(_quote(k) for k in names)]
    lines.extend(",".join(row) for row in zip(*cols))
    return "\r\n".join(lines) + "\r\n"


def write_table(columns: dict, out, *, parquet: bool | None = None) -> list:
    """Write the tidy table as CSV at `out` and, with pyarrow installed, as Parquet beside it.

    Parameters
    ----------
    parquet : bool or None
        None: Parquet when pyarrow is importable; True: required; False: CSV only.

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out)
    with atomic_output(out, "w", newline="") as fh:
        fh.write(csv_text(columns))
    written = [out]
    if parquet is not False:
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            if parquet:
                raise SweepError("`--parquet`: pyarrow is not installed; pip install "
                                 "'bondleg[parquet]'") from None
            return written
        table = pa.table({k: (list(v) if np.asarray(v).dtype == object else np.asarray(v))
                          for k, v in columns.items()})
        pq_path = out.with_suffix(".parquet")
        with atomic_path(pq_path) as tmp:
            pq.write_table(table, str(tmp))
        written.append(pq_path)
    return written
