"""The one evaluation of parameter defaults.

A parameter's default is a number or an expression of other parameters (a body's mass from a
density and its dimensions, a slender bar's inertia ``m L^2 / 12``). :class:`Defaults`
evaluates them, each after the ones it reads, from Python text in the names ``ps_<i>``
(``ps_3`` is parameter 3) that :func:`default_code` prints from the sympy expressions.

Every layer that needs parameter values evaluates them here: a compiled model
(``CompiledModel.params``, from the text stored in its kernel module, without sympy) and a
mechanism (``mechanisms.Mechanism.param_values``, from its own expressions, for assembly and
checks), so a derived value is the same double in the kernel, the assembled initial state,
``bondleg simulate``, ``bondleg sweep`` and the Python API.

Importing this module loads no sympy; :func:`default_code` does.
"""

from __future__ import annotations

import math

from ._spec import dependency_order
from .errors import CodegenError

__all__ = ["Defaults", "DefaultError", "default_code"]

#: the builtins the printer's Python text uses (abs, min, max); eval sees no others
_BUILTINS = {"abs": abs, "min": min, "max": max}


class DefaultError(CodegenError):
    """A derived default that is not a finite real number at the values it reads.

    Attributes
    ----------
    name : str
        The parameter.
    used : dict of str -> float
        The values its default read.
    """

    def __init__(self, name: str, used: dict):
        self.name = name
        self.used = dict(used)
        shown = ", ".join(f"{k} = {v:g}" for k, v in sorted(self.used.items())) or "no other parameter"
        super().__init__(f"the default of `{name}` is not a finite real number ({shown}); give "
                         f"values for which it is, or a value for `{name}` itself")


def default_code(names, exprs: dict) -> dict:
    """``{name: {"code": text, "deps": [index, ...]}}`` of derived defaults.

    Parameters
    ----------
    names : sequence of str
        Every parameter, in order (``ps_<i>`` is ``names[i]``).
    exprs : dict of str -> sympy.Expr
        The defaults that are expressions of other parameters.

    Raises
    ------
    CodegenError
        A default that names something that is not a parameter.
    """
    # sympy and the printer load only here: CompiledModel.params (the run path) needs neither
    import sympy as sp

    from ._printers import py_expr

    index = {n: i for i, n in enumerate(names)}
    out = {}
    for name, e in exprs.items():
        if name not in index:
            raise CodegenError(f"a derived default names `{name}`, which is not a parameter; "
                               f"parameters: {', '.join(names)}")
        e = sp.sympify(e, strict=True)
        bad = sorted(s.name for s in e.free_symbols if s.name not in index)
        if bad:
            raise CodegenError(
                f"derived default of `{name}` uses {', '.join(bad)}, which are not parameters")
        e = e.xreplace({s: sp.Symbol(f"ps_{index[s.name]}") for s in e.free_symbols})  # as codegen's
        deps = sorted(int(s.name[3:]) for s in e.free_symbols)
        out[name] = {"code": py_expr(e), "deps": deps}
    return out


class Defaults:
    """The defaults of a model's parameters and their evaluation.

    Parameters
    ----------
    names : sequence of str
        Every parameter, in order.
    values : sequence of float or None
        The numeric defaults (None: none, or derived).
    exprs : dict
        ``{name: {"code": text, "deps": [index, ...]}}`` (:func:`default_code`) of the
        derived ones. The text is project-made by the printer, never a user's string.

    Raises
    ------
    CodegenError
        When the derived defaults read each other in a cycle.
    """

    def __init__(self, names, values, exprs: dict):
        self.names = tuple(names)
        self.base = list(values)
        self.exprs = dict(exprs)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.order = dependency_order({n: [self.names[d] for d in e["deps"]]
                                       for n, e in self.exprs.items()})
        self._code: dict = {}

    def evaluate(self, overrides: dict | None = None) -> list:
        """The values of every parameter (``None`` where a parameter has none).

        Parameters
        ----------
        overrides : dict of str -> float
            Values given (checked numbers); a derived default is recomputed from them
            unless it is given itself.

        Raises
        ------
        CodegenError
            A derived default whose inputs have no value (the message names them).
        DefaultError
            A derived default that is not a finite real number.
        """
        overrides = overrides or {}
        values = list(self.base)
        for k, v in overrides.items():
            values[self.index[k]] = v
        for name in self.order:
            if name in overrides:
                continue
            deps = self.exprs[name]["deps"]
            missing = [self.names[d] for d in deps if values[d] is None]
            if missing:
                raise CodegenError(
                    f"cannot compute the default of `{name}`: {', '.join(missing)} has no value; "
                    f"pass it, e.g. model.params({missing[0]}=...)")
            ns = {f"ps_{i}": v for i, v in enumerate(values)}
            # only what the printer emits: math.* and three builtins (no other builtins)
            ns.update(math=math, __builtins__=_BUILTINS)
            code = self._code.get(name)
            if code is None:
                code = compile(self.exprs[name]["code"], f"<default of {name}>", "eval")
                self._code[name] = code
            try:
                v = eval(code, ns)  # noqa: S307 - printed by the project from sympy, see default_code
                v = float(v)
            except (ArithmeticError, ValueError, TypeError):
                v = math.nan
            if not math.isfinite(v):
                raise DefaultError(name, {self.names[d]: values[d] for d in deps})
            values[self.index[name]] = v
        return values
