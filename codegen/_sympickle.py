"""Pickling derived systems so that loading them does not evaluate every expression again.

sympy pickles ``a + b`` as ``Add(a, b)``: unpickling calls the constructor,
which flattens, sorts and merges terms again for every node (Jansen's linkage:
0.7 s of CPU to load what is already canonical). :func:`dumps` writes sums,
products, powers and function applications as their class and arguments, and
loading puts them together without evaluation (``Add._from_args``,
``Pow(b, e, evaluate=False)``, ``sin(x, evaluate=False)``). The arguments are the
stored, already canonical ones, so the loaded expressions equal the originals
(same arguments in the same order, same hash). Pickle's memo keeps shared
subexpressions shared. Everything else pickles as usual.

Only for the derived-system cache (:func:`codegen.cache.get_or_derive`), whose
files are the user's own (:mod:`codegen.cache` checks the tree).
"""

from __future__ import annotations

import io
import pickle

import sympy as sp
from sympy.core.function import AppliedUndef

__all__ = ["dumps"]

_ASSOC = (sp.Add, sp.Mul)


def _assoc(cls, args):
    return cls._from_args(args)


def _pow(base, exp):
    return sp.Pow(base, exp, evaluate=False)


def _apply(cls, args):
    return cls(*args, evaluate=False)


class _Pickler(pickle.Pickler):
    def reducer_override(self, obj):
        t = type(obj)
        if t is sp.Add or t is sp.Mul:
            return _assoc, (t, obj.args)
        if t is sp.Pow:
            return _pow, obj.args
        if isinstance(obj, sp.Function) and not isinstance(obj, AppliedUndef) \
                and type(t) is sp.FunctionClass and t.__module__.startswith("sympy."):
            # sympy's own functions (sin, cos, sqrt's Pow aside, exp, Abs, sign, ...)
            return _apply, (t, obj.args)
        return NotImplemented


def dumps(obj) -> bytes:
    """`obj` pickled (highest protocol) with sympy's sums, products, powers and function
    applications rebuilt without evaluation when loaded."""
    buf = io.BytesIO()
    _Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    return buf.getvalue()
