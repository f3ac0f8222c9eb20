"""The derived system: what `derive_equations` hands to code generation.

A derived system is the descriptor form of a bond graph's causal equations::

    M(x, p) xdot = F(x, u, p, t)          (n_states rows)
    y = g(x, xdot, u, p, t)                (outputs: every bond's effort, flow, power)

``M`` is never inverted symbolically. Rows of ``M`` that are unit vectors are
kinematic rows (``theta_dot = omega``); the others are dynamic rows. Output
expressions may contain the rate symbols ``<state>_dot`` (efforts of
derivative-causality inertias are accelerations times masses); a kernel computes
``xdot`` first and then the outputs.

Names are identifier-safe (namespaced element names ``thigh.J`` become
``thigh_J`` in symbol names) so that every expression string of the JSON form
can be read back with :func:`bondgraph.expressions.parse_expression` (which
never evaluates code) using only the state, input, parameter and rate names
and ``t``; :meth:`DerivedSystem.from_json_dict` does that.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
from dataclasses import dataclass, field

import sympy as sp

from ._symbolic import Memo, dag_digest, fast_str, name_shared, tree_size
from .errors import ModelError
from .expressions import RESERVED, check_identifier, parse_expression

__all__ = ["DerivedSystem", "StateInfo"]


@dataclass(frozen=True)
class StateInfo:
    """One state of a derived system.

    Attributes
    ----------
    name : str
        Identifier-safe symbol name, e.g. ``v_link1_J`` or ``link1_theta``.
    kind : str
        ``"flow"`` (an inertia's flow, e.g. a velocity), ``"momentum"`` (an
        inertia's generalised momentum), ``"displacement"`` (a capacitor's
        generalised displacement, or an integrated flow needed by a modulus).
    element : str
        The element (or, for an integrated displacement, the element or
        junction whose flow is integrated) the state belongs to.
    """

    name: str
    kind: str
    element: str


@dataclass(frozen=True)
class DerivedSystem:
    """Descriptor-form equations ``M(x, p) xdot = F(x, u, p, t)`` of a bond graph.

    Attributes
    ----------
    name : str
        The graph's name.
    states : tuple of sympy.Symbol, length n_states
        State vector ``x`` in its documented order: storage elements in
        integral causality in declaration order, then integrated
        displacements in declaration order.
    state_info : tuple of StateInfo
    rates : tuple of sympy.Symbol
        ``xdot`` symbols, named ``<state>_dot``.
    inputs : tuple of sympy.Symbol
        External inputs ``u`` in declaration order.
    params : tuple of sympy.Symbol
        Parameters ``p`` in declaration order.
    param_defaults : dict of str -> float
        Numeric default of every parameter (derived defaults evaluated).
    param_default_exprs : dict of str -> sympy.Expr
        Defaults that are expressions of other parameters (e.g.
        ``J1 = m1*l1**2/12``); recomputed from overrides unless given.
    param_units : dict of str -> str
        The unit of each parameter that declares one (``g.param("m", 1.0, unit="kg")``).
    t : sympy.Symbol
        Time.
    M : sympy.Matrix, shape (n_states, n_states)
    F : sympy.Matrix, shape (n_states, 1)
    outputs : dict of str -> sympy.Expr
        ``e_<bond>``, ``f_<bond>``, ``P_<bond>`` for every bond, in bond order.
    bonds : tuple of dict
        One record per bond: ``index``, ``name``, ``tail``, ``head``,
        ``effort_in`` (the element that receives effort: the causal stroke end).
    dependent : tuple of str
        Storage elements in derivative causality.
    loops : tuple of tuple of str
        Algebraic loops found (the tear variables of each, by name).
    singularities : tuple of (str, sympy.Expr, str)
        One per algebraic loop whose matrix depends on the states: a name, the
        loop's determinant scaled into [-1, 1] (by the product of its rows'
        lengths), and a description. It is zero exactly where the loop loses
        rank, a singular configuration of a closed chain (a four-bar folding
        flat); compiled models stop there with a status that says so.
    """

    name: str
    states: tuple
    state_info: tuple
    rates: tuple
    inputs: tuple
    params: tuple
    param_defaults: dict
    t: sp.Symbol
    M: sp.Matrix
    F: sp.Matrix
    outputs: dict
    bonds: tuple = ()
    dependent: tuple = ()
    loops: tuple = ()
    singularities: tuple = ()
    param_default_exprs: dict = field(default_factory=dict)
    param_units: dict = field(default_factory=dict)

    # -- names ---------------------------------------------------------------
    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_params(self) -> int:
        return len(self.params)

    @property
    def n_inputs(self) -> int:
        return len(self.inputs)

    @property
    def state_names(self) -> tuple:
        return tuple(s.name for s in self.states)

    @property
    def param_names(self) -> tuple:
        return tuple(s.name for s in self.params)

    @property
    def input_names(self) -> tuple:
        return tuple(s.name for s in self.inputs)

    @property
    def state_index(self) -> dict:
        return {s.name: i for i, s in enumerate(self.states)}

    @property
    def param_index(self) -> dict:
        return {s.name: i for i, s in enumerate(self.params)}

    # -- views -----------------------------------------------------------------
    def kinematic_rows(self) -> tuple:
        """Indices ``i`` whose row of ``M`` is the unit vector ``e_i``."""
        rows = []
        n = self.n_states
        for i in range(n):
            if all((self.M[i, j] == (1 if i == j else 0)) for j in range(n)):
                rows.append(i)
        return tuple(rows)

    def value_references(self) -> dict:
        """The value-reference layout of the exported FMU (and of the JSON contract).

        Real value references are contiguous blocks in this order: the states,
        their derivatives ``der(<state>)``, the parameters, the inputs, the outputs;
        the variable ``i`` of a block has value reference ``offset + i`` in the
        order of :attr:`state_names`, :attr:`param_names`, :attr:`input_names` and
        :attr:`outputs`. An FMU appends ``time`` and its solver settings at ``end``.

        Returns
        -------
        dict
            ``{"state": 0, "derivative": n, "param": 2n, "input": 2n + n_params,
            "output": ..., "end": ...}``.
        """
        n, np_, nu, ny = self.n_states, self.n_params, self.n_inputs, len(self.outputs)
        return {"state": 0, "derivative": n, "param": 2 * n, "input": 2 * n + np_,
                "output": 2 * n + np_ + nu, "end": 2 * n + np_ + nu + ny}

    def to_json_dict(self, *, fast: bool | None = None) -> dict:
        """The JSON contract of ``bondleg equations --format json``.

        ``{"states", "inputs", "params": {name: default}, "M", "F", "outputs"}``
        plus ``"rates"`` (the ``xdot`` names outputs may use), ``"t"``,
        ``"bonds"``, ``"units"`` (parameter units, where declared) and
        ``"value_references"`` (the FMU's value-reference offsets, see
        :meth:`value_references`). Every expression is a string that
        :func:`bondgraph.expressions.parse_expression` reads (never ``sympify``,
        which runs Python); :meth:`from_json_dict` reads the whole form back.

        ``"subexpressions"`` is a list of ``[name, expression]`` pairs, empty for
        small models: for large ones, every subexpression that M, F or the outputs
        share is written once under a name (``cse0``, ``cse1``, ...; the prefix is
        lengthened if a model name starts with it), in order, each using only the
        names before it. Without them the equations of a closed chain written as
        trees run to gigabytes (Jansen's linkage: 2 GB); with them, megabytes.

        Parameters
        ----------
        fast : bool, optional
            Print with :func:`bondgraph._symbolic.fast_str` (fully parenthesised,
            built once per distinct subexpression), sharing subexpressions by name,
            instead of ``sympy.sstr``. Default: only for large models (over 20,000
            tree nodes in all).
        """
        exprs = list(self.M) + list(self.F) + list(self.outputs.values())
        if fast is None:
            cache = Memo()
            fast = sum(tree_size(e, cache) for e in exprs) > 20_000
        subexpressions = []
        if fast:
            pcache, named = Memo(), {}
            for e, name in name_shared(exprs, self.names_in_use()):
                subexpressions.append([name, fast_str(e, pcache, named)])
                named[e] = name

            def pr(e):
                return fast_str(e, pcache, named)
        else:
            from .expressions import contract_str as pr
        n = self.n_states
        return {
            "name": self.name,
            "subexpressions": subexpressions,
            "states": list(self.state_names),
            "rates": [r.name for r in self.rates],
            "inputs": list(self.input_names),
            "params": {k: float(v) for k, v in self.param_defaults.items()},
            "t": self.t.name,
            "M": [[pr(self.M[i, j]) for j in range(n)] for i in range(n)],
            "F": [pr(self.F[i, 0]) for i in range(n)],
            "outputs": {k: pr(v) for k, v in self.outputs.items()},
            "bonds": [dict(b) for b in self.bonds],
            "dependent": list(self.dependent),
            "units": {k: str(v) for k, v in (getattr(self, "param_units", None) or {}).items() if v},
            "value_references": self.value_references(),
        }

    def names_in_use(self) -> set:
        """The names of the states, rates, inputs, parameters and ``t``."""
        return {*self.state_names, *(r.name for r in self.rates), *self.input_names,
                *self.param_defaults, self.t.name}

    @classmethod
    def from_json_dict(cls, d: dict) -> "DerivedSystem":
        """Read the JSON form of :meth:`to_json_dict` back, parsing every expression safely.

        Raises
        ------
        ModelError
            Naming the field (``M[1][0]``, ``outputs.P_mass``) that is missing,
            malformed, or holds an expression that is refused.
        """


        if not isinstance(d, dict):
            raise ModelError(f"equations JSON: expected an object, got {type(d).__name__}")
        known = ("name", "subexpressions", "states", "rates", "inputs", "params", "t", "M", "F",
                 "outputs", "bonds", "dependent", "units", "value_references")
        for k in d:
            if k not in known:
                close = difflib.get_close_matches(str(k), known, n=2)
                hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
                raise ModelError(f"equations JSON: unknown field {str(k)[:60]!r}{hint}; the "
                                 f"fields are {', '.join(known)}")
        sys_name = d.get("name", "system")
        if not isinstance(sys_name, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]{0,99}",
                                                             sys_name):
            raise ModelError(f"equations JSON: field 'name' must be a model name (ASCII letters, "
                             f"digits, '_', '-', '.', at most 100), got {str(sys_name)[:60]!r}")
        # no name may shadow a function of the expressions (sin, sqrt, where, ...) or pi
        reserved = RESERVED - {"t"}

        def field_(key, kind):
            if key not in d:
                raise ModelError(f"equations JSON: missing field {key!r}")
            v = d[key]
            if not isinstance(v, kind):
                raise ModelError(f"equations JSON: field {key!r} must be a {kind.__name__}, got "
                                 f"{type(v).__name__}")
            return v

        def names(key):
            out = field_(key, list)
            for i, n in enumerate(out):
                check_identifier(n, f"equations JSON {key}[{i}]", reserved=reserved)
            return out

        states, rates, inputs = names("states"), names("rates"), names("inputs")
        params = field_("params", dict)
        for n, v in params.items():
            check_identifier(n, "equations JSON params", reserved=reserved)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ModelError(f"equations JSON: params.{n} must be a finite number, got "
                                 f"{v!r}")
        if len(rates) != len(states):
            raise ModelError(f"equations JSON: {len(rates)} rates for {len(states)} states")
        tname = d.get("t", "t")
        check_identifier(tname, "equations JSON t", reserved=reserved)
        sym = {n: sp.Symbol(n, real=True) for n in [*states, *rates, *inputs, *params, tname]}
        if len(sym) != len(states) + len(rates) + len(inputs) + len(params) + 1:
            raise ModelError("equations JSON: a name is used twice among states, rates, inputs, "
                             "params and t")
        base = {k: v for k, v in sym.items() if k not in rates}
        big = 1 << 24  # machine-written equations: long, but shallow (depth is still bounded)
        n = len(states)
        # named shared subexpressions (large models): each in the names before it
        subs = d.get("subexpressions", [])
        if not isinstance(subs, list):
            raise ModelError(f"equations JSON: field 'subexpressions' must be a list of "
                             f"[name, expression] pairs, got {type(subs).__name__}")
        scope, scope_no_rates = dict(sym), dict(base)
        for i, item in enumerate(subs):
            if (not isinstance(item, list) or len(item) != 2 or not isinstance(item[0], str)):
                raise ModelError(f"equations JSON: subexpressions[{i}] must be a [name, "
                                 f"expression] pair, got {str(item)[:60]!r}")
            name = check_identifier(item[0], f"equations JSON subexpressions[{i}]",
                                    reserved=reserved)
            if name in scope:
                raise ModelError(f"equations JSON: subexpressions[{i}] {name!r} is already a "
                                 f"name (of a state, rate, input, parameter, t or an earlier "
                                 f"subexpression)")
            what = f"subexpressions[{i}] ({name})"
            try:  # M and F may use only the subexpressions free of rates
                e = parse_expression(item[1], scope_no_rates, what=what, max_length=big)
                scope_no_rates[name] = e
            except ModelError:
                e = parse_expression(item[1], scope, what=what, max_length=big)
            scope[name] = e
        base = scope_no_rates
        sym = scope
        Mraw, Fraw = field_("M", list), field_("F", list)
        if len(Mraw) != n or any(not isinstance(r, list) or len(r) != n for r in Mraw):
            raise ModelError(f"equations JSON: `M` must be {n} rows of {n} expressions")
        if len(Fraw) != n:
            raise ModelError(f"equations JSON: `F` must have {n} expressions")
        M = sp.ImmutableMatrix(n, n, [parse_expression(Mraw[i][j], base, what=f"M[{i}][{j}]",
                                                       max_length=big)
                                      for i in range(n) for j in range(n)])
        F = sp.ImmutableMatrix(n, 1, [parse_expression(Fraw[i], base, what=f"F[{i}]", max_length=big)
                                      for i in range(n)])
        outs = {}
        for k, v in field_("outputs", dict).items():
            check_identifier(k, "equations JSON outputs", reserved=reserved)
            outs[k] = parse_expression(v, sym, what=f"outputs.{k}", max_length=big)
        defaults = {}
        for k, v in params.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ModelError(f"equations JSON: params.{k} must be a number, got {v!r}")
            defaults[k] = float(v)
        units = d.get("units", {})
        if not isinstance(units, dict):
            raise ModelError(f"equations JSON: field 'units' must be an object, got "
                             f"{type(units).__name__}")
        for k, v in units.items():
            if k not in params:
                raise ModelError(f"equations JSON: units.{k} names no parameter")
            if not isinstance(v, str) or len(v) > 100 or not v.isprintable():
                raise ModelError(f"equations JSON: units.{k} must be a short printable string, "
                                 f"got {v!r}")
        bonds = d.get("bonds", [])
        if not isinstance(bonds, list) or not all(
                isinstance(b, dict) and all(isinstance(k, str) and (v is None or isinstance(
                    v, (str, int)) and not isinstance(v, bool)) for k, v in b.items())
                for b in bonds):
            raise ModelError("equations JSON: field 'bonds' must be a list of objects of names "
                             "and numbers (as `bondleg equations --format json` writes it)")
        dependent = d.get("dependent", [])
        if not isinstance(dependent, list) or not all(isinstance(x, str) for x in dependent):
            raise ModelError("equations JSON: field 'dependent' must be a list of names")
        for i, x in enumerate(dependent):
            check_identifier(x, f"equations JSON dependent[{i}]", dotted=True, reserved=())
        vref = d.get("value_references", {})
        if not isinstance(vref, dict):
            raise ModelError("equations JSON: field 'value_references' must be an object")
        return cls(
            name=sys_name, states=tuple(sym[s_] for s_ in states),
            state_info=tuple(StateInfo(s_, "unknown", "") for s_ in states),
            rates=tuple(sym[r] for r in rates), inputs=tuple(sym[u] for u in inputs),
            params=tuple(sym[p] for p in params), param_defaults=defaults, t=sym[tname], M=M,
            F=F, outputs=outs, bonds=tuple(dict(b) for b in bonds),
            dependent=tuple(dependent), param_units=dict(units))

    def content_hash(self) -> str:
        """A hash of everything that determines generated code (not the defaults).

        Expressions are hashed as DAGs (each distinct subexpression once), so this
        stays fast for models whose expressions share large subexpressions.
        """
        h = hashlib.sha256()
        head = {
            "name": self.name,
            "states": list(self.state_names),
            "rates": [r.name for r in self.rates],
            "inputs": list(self.input_names),
            "params": list(self.param_names),
            "outputs": list(self.outputs),
        }
        h.update(json.dumps(head, sort_keys=True).encode())
        exprs = list(self.M) + list(self.F) + list(self.outputs.values())
        return dag_digest(exprs, h)

    def __repr__(self) -> str:
        return (
            f"DerivedSystem({self.name!r}, states={list(self.state_names)}, "
            f"inputs={list(self.input_names)}, params={list(self.param_names)}, "
            f"dependent={list(self.dependent)})"
        )
