"""The parameters of a mechanism: declared ones, gravity, and the masses and inertias of its
bodies, with their defaults and their one numeric evaluation (:meth:`ParameterMixin.param_values`).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Mapping
from functools import cached_property

import sympy as sp

from bondgraph.errors import ModelError
from bondgraph.expressions import parse_expression
from codegen.errors import CodegenError
from codegen.params import DefaultError, Defaults, default_code

from .parts import (
    Parameter,
)
from .parts import is_num as _is_num
from .parts import suggest as _suggest

__all__ = ["ParameterMixin"]


class ParameterMixin:
    """The parameter part of :class:`~mechanisms.mechanism.Mechanism`: reading numbers and
    expressions of the file, the defaults and their values."""

    # ------------------------------------------------------------------ parameters
    def _parameters(self, parameters):
        out = {}
        items = parameters.items() if isinstance(parameters, Mapping) else (
            (p.name, p) for p in (parameters or ()))
        for k, v in items:
            path = f"parameters.{k}"
            self._ident(k, path, "parameter")
            if k == "g":
                raise self._err(path, "`g` is the gravity parameter; set `gravity` instead, or "
                                "rename the parameter")
            p = v if isinstance(v, Parameter) else Parameter(k, v)
            if not p.path:
                p = dataclasses.replace(p, path=path)
            if isinstance(p.default, bool) or not (_is_num(p.default) or isinstance(p.default, str)):
                raise self._err(path, f"a parameter's default must be a number or an expression, "
                                f"got {p.default!r}")
            out[k] = p
        return out

    def _parse(self, raw, names, path, what="expression"):
        if isinstance(raw, bool) or not (_is_num(raw) or isinstance(raw, (str, sp.Basic))):
            raise self._err(path, f"expected a number or an expression string, got {raw!r}")
        if isinstance(raw, sp.Basic):
            return raw
        try:
            return parse_expression(raw, names, what=what)
        except ModelError as err:
            hint = ""
            if isinstance(raw, str) and re.fullmatch(
                    r"\s*[-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?\s*[A-Za-z][A-Za-z0-9^*/ .]*", raw):
                hint = ("; values are plain numbers in SI units (kg, m, s, N, rad): write "
                        f"{raw.split()[0] if raw.split() else raw} without the unit (a parameter "
                        "may declare its unit: `{ value = 0.6, unit = \"kg\" }`)")
            raise self._err(path, str(err) + hint) from None

    def _param_names(self) -> dict:
        """The names of a parameter expression: the parameters only."""
        return {n: sp.Symbol(n, real=True) for n in self.param_defaults}

    @cached_property
    def param_defaults(self) -> dict:
        """``{name: default}``: numbers or sympy expressions of other parameters, in order.

        The user's parameters, then ``g``, then ``<body>_m`` and ``<body>_J``
        for bodies whose mass or inertia is not a bare parameter name.
        """
        base = {n: sp.Symbol(n, real=True) for n in self.parameters}
        base["g"] = sp.Symbol("g", real=True)
        out = {}
        for n, p in self.parameters.items():
            out[n] = self._parse(p.default, base, p.path)
        out["g"] = self._parse(self.gravity, base, "gravity")
        for b in self.bodies:
            for key, val in (("m", b.mass), ("J", b.inertia)):
                if key == "J" and not b.rotates:
                    continue
                if isinstance(val, str) and val in self.parameters:
                    continue
                pname = f"{b.name}_{key}"
                if pname in base:
                    raise self._err(f"parameters.{pname}", f"the name is taken by body "
                                    f"{b.name!r}'s {'mass' if key == 'm' else 'inertia'}; rename "
                                    f"the parameter")
                if key == "J" and val == "slender":
                    out[pname] = self._slender(b)
                elif (key == "J" and isinstance(val, str) and val.isidentifier()
                      and val not in base and difflib.get_close_matches(val, ["slender"], 1, 0.7)):
                    raise self._err(f"{b.path}.inertia", f"unknown name {val!r} (did you mean "
                                    "\"slender\", a slender bar between the body's two points?)")
                else:
                    out[pname] = self._parse(val, base, f"{b.path}.{'mass' if key == 'm' else 'inertia'}")
                base[pname] = sp.Symbol(pname, real=True)
        # check references (in order-independent fashion) and cycles
        known = set(base.values())
        for n, d in out.items():
            bad = sp.sympify(d, strict=True).free_symbols - known
            if bad:
                raise self._err(f"parameters.{n}", f"unknown names {sorted(map(str, bad))}")
        return out

    def _slender(self, b):
        pts = list(b.points.items())
        if len(pts) != 2:
            raise self._err(f"{b.path}.inertia", f"`slender` needs exactly two points (the bar's "
                            f"ends); body {b.name!r} has {len(pts)}: give the inertia instead")
        ns = {n: sp.Symbol(n, real=True) for n in self.parameters}
        (pa, a), (pb, c) = pts
        va = self._vec(a, ns, f"{b.path}.points.{pa}")
        vb = self._vec(c, ns, f"{b.path}.points.{pb}")
        L2 = (vb[0] - va[0]) ** 2 + (vb[1] - va[1]) ** 2
        m = (sp.Symbol(b.mass, real=True) if isinstance(b.mass, str) and b.mass in self.parameters
             else sp.Symbol(f"{b.name}_m", real=True))
        return m * L2 / 12

    def _vec(self, v, ns, path):
        if not isinstance(v, (tuple, list)) or len(v) != 2:
            raise self._err(path, f"expected a pair [x, y], got {v!r}")
        return (self._parse(v[0], ns, f"{path}[0]"), self._parse(v[1], ns, f"{path}[1]"))

    def param_values(self, overrides: dict | None = None) -> dict:
        """Numeric parameter values ``{name: float}``: defaults, `overrides`, derived defaults.

        A default that is an expression of other parameters is recomputed from
        the overridden values unless it is overridden itself.
        """
        overrides = dict(overrides or {})
        unknown = [k for k in overrides if k not in self.param_defaults]
        if unknown:
            raise ModelError(f"mechanism {self.name!r}: unknown parameter {unknown[0]!r}"
                             f"{_suggest(unknown[0], self.param_defaults)}; its parameters: "
                             f"{', '.join(self.param_defaults)}")
        vals: dict = {}
        for k, v in overrides.items():
            if isinstance(v, bool) or not _is_num(v) or not math.isfinite(float(v)):
                raise ModelError(f"mechanism {self.name!r}: parameter {k!r} must be a finite "
                                 f"number, got {v!r}")
            vals[k] = float(v)
        try:
            values = self._defaults.evaluate(vals)
        except DefaultError as err:  # say which field and why, as sympy sees it
            k = err.name
            d = sp.sympify(self.param_defaults[k], strict=True)
            names = {s.name for s in d.free_symbols}
            self._real(k, d.xreplace({sp.Symbol(n, real=True): err.used[n] for n in names}),
                       err.used, names)
            raise self._err(self._param_path(k), f"{err}") from None
        return dict(zip(self.param_defaults, values))

    @cached_property
    def _defaults(self) -> Defaults:
        """The defaults in the one evaluation of :mod:`codegen.params` (which a compiled model
        of this mechanism uses too): the numbers as the bond graph holds them (``float``), the
        expressions of other parameters as printed code."""
        base, exprs = [], {}
        for k, d in self.param_defaults.items():
            e = sp.sympify(d, strict=True)
            if e.free_symbols:
                base.append(None)
                exprs[k] = e
            else:
                self._real(k, e, {}, ())  # a finite real number, else a ModelError naming it
                base.append(float(e))
        try:
            return Defaults(list(self.param_defaults), base,
                            default_code(list(self.param_defaults), exprs))
        except CodegenError:
            pending = dict(exprs)
            while True:
                free = [k for k, e in pending.items()
                        if not ({s.name for s in e.free_symbols} & set(pending))]
                if not free:
                    break
                for k in free:
                    del pending[k]
            raise ModelError(f"mechanism {self.name!r}: the defaults of {sorted(pending)} depend "
                             f"on each other in a cycle; give one of them a number") from None

    def _param_path(self, k: str) -> str:
        if k in self.parameters:
            return self.parameters[k].path or f"parameters.{k}"
        if k == "g":
            return "gravity"
        for b in self.bodies:
            if k == f"{b.name}_m":
                return f"{b.path}.mass"
            if k == f"{b.name}_J":
                return f"{b.path}.inertia"
        return f"parameters.{k}"

    def _real(self, k: str, e, vals: dict, names) -> float:
        """The value of parameter `k`'s default `e` (numbers substituted): a finite real
        double, else a ModelError naming its field and line and the values it used."""
        try:
            v = complex(sp.N(e, 17))
        except (TypeError, ValueError, OverflowError, ZeroDivisionError):
            v = complex(math.nan)
        if math.isfinite(v.real) and math.isfinite(v.imag) and \
                abs(v.imag) <= 1e-12 * max(abs(v.real), 1.0):
            return v.real
        used = ", ".join(f"{n} = {vals[n]:g}" for n in sorted(names)) or "no other parameter"
        what = ("not a real number" if math.isfinite(v.real) and math.isfinite(v.imag)
                else "not finite")
        raise self._err(self._param_path(k), f"the value of `{k}` is {what} ({used}); give "
                        "values for which it is a finite real number")

    def _value(self, raw, pv, path):
        e = self._parse(raw, self._param_names(), path)
        v = e.xreplace({sp.Symbol(k, real=True): x for k, x in pv.items()})
        try:
            return float(v)
        except TypeError:
            raise self._err(path, f"{raw!r} is not a number with the parameters given") from None

    def _known(self, values):
        """The entries of `values` that are parameters of this mechanism."""
        return {k: float(v) for k, v in (values or {}).items() if k in self.param_defaults}
