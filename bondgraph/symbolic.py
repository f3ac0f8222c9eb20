"""Sympy helpers shared with the code generator: memoised substitution and free symbols,
time derivatives, linear splits (the public face of :mod:`bondgraph._symbolic`)."""

from ._symbolic import (
    Memo,
    linear_split,
    memo_free_symbols,
    memo_rename,
    memo_xreplace,
    quick_float_zero,
    symbols_in,
    time_derivative,
)

__all__ = ["Memo", "quick_float_zero", "memo_xreplace", "memo_rename", "memo_free_symbols", "symbols_in",
           "time_derivative", "linear_split"]
