"""Building bond graphs: elements, bonds, parameters, ports and submodels.

A :class:`BondGraph` is mutable while it is built; :meth:`BondGraph.freeze`
validates it and returns an immutable :class:`FrozenGraph` whose elements and
bonds are numbered (the numbering is the declaration order, so it is stable).

Example
-------
>>> from bondgraph import BondGraph, Se, I, C, R, One
>>> g = BondGraph("rlc")
>>> V = g.param("V", 1.0); L = g.param("L", 1.0); Cc = g.param("C", 1.0); Rr = g.param("R", 1.0)
>>> g.add(Se("src", V), One("loop"), I("ind", L), C("cap", compliance=Cc), R("res", Rr))
>>> for b in ("ind", "cap", "res"):
...     _ = g.bond("loop", b)
>>> _ = g.bond("src", "loop")
>>> fg = g.freeze()
>>> fg.n_bonds
4

Submodels are bond graphs with named ports; :meth:`BondGraph.add_submodel`
copies one in under a namespace (``thigh.J``), binding its parameters to
expressions of the parent's, and its ports become ``<namespace>.<port>``.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from .elements import (
    JUNCTION_KINDS,
    ONE_PORT_KINDS,
    TWO_PORT_KINDS,
    Element,
    _check_name,
)
from .errors import ModelError, ValidationError
from .expressions import check_identifier, parse_expression

__all__ = ["BondGraph", "FrozenGraph", "Param", "Bond", "Port", "sanitize", "T"]

#: the time symbol every graph shares
T = sp.Symbol("t", real=True)


def sanitize(name: str) -> str:
    """The identifier-safe symbol name of a (namespaced) name: ``thigh.J`` -> ``thigh_J``."""
    return name.replace(".", "_")


def _check_graph_name(name) -> str:
    if not isinstance(name, str) or not name:
        raise ModelError(f"BondGraph: name must be a non-empty string, got {name!r}")
    if len(name) > 100 or not all(ch.isascii() and (ch.isalnum() or ch in "_-.+ ") for ch in name):
        raise ModelError(
            f"BondGraph name {name[:60]!r}: use at most 100 ASCII letters, digits, spaces and "
            f"'_-.+'; rename it")
    return name


def _suggest(name: str, known) -> str:
    close = difflib.get_close_matches(name, list(known), n=3)
    return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""


@dataclass(frozen=True)
class Param:
    """A parameter: its name, symbol, default (a number or an expression of other parameters)."""

    name: str
    symbol: sp.Symbol
    default: Any = None
    doc: str = ""
    unit: str = ""


@dataclass(frozen=True)
class Bond:
    """A bond with power pointing from `tail` to `head` (element names)."""

    tail: str
    head: str
    name: str


@dataclass(frozen=True)
class Port:
    """A named port of a submodel: an alias of one of its junctions."""

    name: str
    element: str
    optional: bool = False
    doc: str = ""


@dataclass(frozen=True)
class Displacement:
    """An integrated flow: ``d/dt symbol = flow of element`` (a 1-port or a 1-junction)."""

    name: str
    symbol: sp.Symbol
    element: str
    doc: str = ""


@dataclass(frozen=True)
class Probe:
    """A placeholder symbol for the effort or flow of an element, substituted at derivation."""

    symbol: sp.Symbol
    var: str  # "e" or "f"
    element: str


class BondGraph:
    """A bond graph under construction.

    Parameters
    ----------
    name : str
        The graph's name (used in messages and as the model name).
    doc : str
        A description.
    """

    def __init__(self, name: str, doc: str = ""):
        self.name = _check_graph_name(name)
        self.doc = doc
        self._elements: dict[str, Element] = {}
        self._bonds: list[Bond] = []
        self._params: dict[str, Param] = {}
        self._inputs: dict[str, sp.Symbol] = {}
        self._displacements: dict[str, Displacement] = {}
        self._probes: dict[str, Probe] = {}
        self._ports: dict[str, Port] = {}
        # ports of instantiated submodels: full port name -> Port (with full element name)
        self._sub_ports: dict[str, Port] = {}
        self._port_uses: dict[str, int] = {}
        self._problems: list[str] = []

    # ------------------------------------------------------------------ declarations
    def _check_free_symbol_name(self, name: str, what: str):
        check_identifier(name, what, dotted=True)
        for table, label in (
            (self._params, "parameter"),
            (self._inputs, "input"),
            (self._displacements, "displacement"),
        ):
            if name in table:
                raise ModelError(f"{what} {name!r}: the name is already used by a {label}; rename one")

    def param(self, name: str, default: Any = None, *, doc: str = "", unit: str = "") -> sp.Symbol:
        """Declare a parameter and return its symbol.

        Parameters
        ----------
        name : str
            Parameter name (namespaced names ``thigh.m`` allowed; the symbol is ``thigh_m``).
        default : float, str or sympy.Expr, optional
            A number, or an expression of other parameters (``"m1*l1**2/12"``),
            re-evaluated from overridden values unless the parameter itself is given.
        """
        if name in self._params:
            p = self._params[name]
            if default is not None and p.default is not None and p.default != default:
                raise ModelError(
                    f"parameter {name!r}: declared twice with different defaults "
                    f"({p.default!r} and {default!r}); declare it once"
                )
            return p.symbol
        self._check_free_symbol_name(name, "parameter")
        sym = sp.Symbol(sanitize(name), real=True)
        self._params[name] = Param(name, sym, default, doc, unit)
        return sym

    def params(self, spec: str | dict) -> tuple:
        """Declare several parameters: ``g.params({"m": 1.0, "k": 2.0})`` -> symbols."""
        if isinstance(spec, str):
            return tuple(self.param(n) for n in spec.split())
        return tuple(self.param(n, d) for n, d in spec.items())

    def input(self, name: str, doc: str = "") -> sp.Symbol:
        """Declare an external input ``u`` (a kernel argument) and return its symbol."""
        if name in self._inputs:
            return self._inputs[name]
        self._check_free_symbol_name(name, "input")
        sym = sp.Symbol(sanitize(name), real=True)
        self._inputs[name] = sym
        return sym

    def displacement(self, name: str, of: str, doc: str = "") -> sp.Symbol:
        """Declare the integral of an element's flow as a state usable in moduli.

        Parameters
        ----------
        name : str
            Name of the displacement (e.g. ``theta``); its symbol is ``sanitize(name)``.
        of : str
            A one-port element (its flow) or a 1-junction (its common flow).
        """
        if name in self._displacements:
            raise ModelError(f"displacement {name!r}: declared twice; declare it once")
        self._check_free_symbol_name(name, "displacement")
        of = self._resolve(of, f"displacement {name!r}")
        sym = sp.Symbol(sanitize(name), real=True)
        self._displacements[name] = Displacement(name, sym, of, doc)
        return sym

    def flow_of(self, element: str) -> sp.Symbol:
        """A symbol standing for the flow of a one-port element or 1-junction, for use in expressions."""
        return self._probe("f", element)

    def effort_of(self, element: str) -> sp.Symbol:
        """A symbol standing for the effort of a one-port element or 0-junction."""
        return self._probe("e", element)

    def _probe(self, var: str, element: str) -> sp.Symbol:
        element = self._resolve(element, f"{var}-probe")
        name = f"{var}__{sanitize(element)}"
        if name not in self._probes:
            self._probes[name] = Probe(sp.Symbol(name, real=True), var, element)
        return self._probes[name].symbol

    # ------------------------------------------------------------------ elements and bonds
    def add(self, *elements: Element):
        """Add elements; returns the element (or the tuple of them)."""
        for el in elements:
            if not isinstance(el, Element):
                raise ModelError(
                    f"graph {self.name!r}: add() takes elements (Se, Sf, C, I, R, TF, GY, MTF, "
                    f"MGY, ZeroJunction, OneJunction), got {type(el).__name__}; "
                    f"use add_submodel() for a BondGraph"
                )
            if el.name in self._elements:
                raise ModelError(
                    f"{el.label}: duplicate name; graph {self.name!r} already has "
                    f"{self._elements[el.name].label}; element names must be unique"
                )
            if el.name in self._sub_ports:
                raise ModelError(f"{el.label}: the name is already a port of a submodel; rename it")
            self._elements[el.name] = el
        return elements[0] if len(elements) == 1 else elements

    def _resolve(self, ref: Any, what: str) -> str:
        if isinstance(ref, Element):
            ref = ref.name
        if not isinstance(ref, str):
            raise ModelError(f"{what}: expected an element or port name, got {ref!r}")
        if ref in self._sub_ports:
            return self._sub_ports[ref].element
        if ref in self._ports and ref not in self._elements:
            return self._ports[ref].element
        if ref in self._elements:
            return ref
        known = list(self._elements) + list(self._sub_ports)
        raise ModelError(f"{what}: no element or port named {ref!r} in graph {self.name!r}{_suggest(ref, known)}")

    def bond(self, tail: Any, head: Any, name: str | None = None) -> int:
        """Add a bond with power from `tail` to `head`; returns its index.

        `tail` and `head` are element names, elements, or submodel port names
        (``"thigh.O1_x"``). The bond's name defaults to the name of the one-port
        element it joins (``thigh.J``), else ``b<index>``; output names use it
        (``e_thigh_J``, ``f_thigh_J``, ``P_thigh_J``).
        """
        idx = len(self._bonds)
        what = f"bond {idx} ({tail!r} -> {head!r})"
        t = self._resolve(tail, what)
        h = self._resolve(head, what)
        for ref in (tail, head):
            key = ref.name if isinstance(ref, Element) else ref
            if key in self._sub_ports:
                self._port_uses[key] = self._port_uses.get(key, 0) + 1
        if t == h:
            raise ModelError(f"{what}: a bond must join two different elements")
        if name is not None:
            check_identifier(name, f"{what}: bond name", dotted=True, reserved=())
        if name is None:
            # a bond to a one-port element is named after it (one-ports have one bond)
            one = [e for e in (h, t) if self._elements[e].kind in ONE_PORT_KINDS]
            bname = one[0] if one and not any(b.name == one[0] for b in self._bonds) else f"b{idx}"
        else:
            bname = name
        if any(b.name == bname for b in self._bonds):
            raise ModelError(f"{what}: duplicate bond name {bname!r}; bond names must be unique")
        self._bonds.append(Bond(t, h, bname))
        return idx

    def port(self, name: str, element: str, *, optional: bool = False, doc: str = "") -> None:
        """Expose a junction of this graph as a named port (for use as a submodel)."""
        check_identifier(name, "port", reserved=())
        if name in self._ports:
            raise ModelError(f"port {name!r}: declared twice in graph {self.name!r}")
        el = self._resolve(element, f"port {name!r}")
        if self._elements[el].kind not in JUNCTION_KINDS:
            raise ModelError(
                f"port {name!r}: must alias a junction (0 or 1), but {self._elements[el].label} is not one; "
                f"put a junction between it and the outside"
            )
        self._ports[name] = Port(name, el, optional, doc)

    # ------------------------------------------------------------------ submodels
    def add_submodel(self, sub: "BondGraph", name: str, params: dict | None = None,
                     inputs: dict | None = None) -> "SubmodelHandle":
        """Copy `sub` into this graph under the namespace `name`.

        Parameters
        ----------
        sub : BondGraph
            The submodel (left unchanged; it can be added many times).
        name : str
            Namespace: its element ``J`` becomes ``<name>.J``, port ``P`` becomes ``<name>.P``.
        params : dict, optional
            Bind submodel parameters to numbers or to expressions of this graph's
            parameters (strings are parsed in this graph's namespace). Unbound
            parameters become parameters ``<name>.<param>`` with the submodel's defaults.
        inputs : dict, optional
            Bind submodel inputs likewise; unbound inputs become ``<name>.<input>``.
        """
        if not isinstance(sub, BondGraph):
            raise ModelError(f"add_submodel {name!r}: expected a BondGraph, got {type(sub).__name__}")
        _check_name(name, "submodel")
        params = dict(params or {})
        inputs = dict(inputs or {})
        for k in params:
            if k not in sub._params:
                raise ModelError(
                    f"submodel {name!r} ({sub.name}): unknown parameter {k!r} in `params`"
                    f"{_suggest(k, sub._params)}; its parameters are {sorted(sub._params)}"
                )
        for k in inputs:
            if k not in sub._inputs:
                raise ModelError(
                    f"submodel {name!r} ({sub.name}): unknown input {k!r} in `inputs`; "
                    f"its inputs are {sorted(sub._inputs)}"
                )
        pre = f"{name}."
        sub_ns = sub._namespace()
        mapping: dict[sp.Symbol, Any] = {}
        # parameters: bound ones map to the parent's expression, the rest are namespaced
        parent_ns = self._namespace()
        for pname, p in sub._params.items():
            if pname in params:
                mapping[p.symbol] = self._parse(params[pname], parent_ns, f"submodel {name!r} parameter {pname!r}")
            else:
                mapping[p.symbol] = self.param(pre + pname, None, doc=p.doc, unit=p.unit)
        for pname, p in sub._params.items():
            if pname not in params:
                default = p.default
                if default is not None and not isinstance(default, (int, float)):
                    default = sp.sympify(sub._parse(default, sub_ns, f"parameter {pname!r} default"), strict=True).xreplace(mapping)
                self._params[pre + pname] = Param(pre + pname, mapping[p.symbol], default, p.doc, p.unit)
        for iname, sym in sub._inputs.items():
            if iname in inputs:
                mapping[sym] = self._parse(inputs[iname], parent_ns, f"submodel {name!r} input {iname!r}")
            else:
                mapping[sym] = self.input(pre + iname)
        for dname, d in sub._displacements.items():
            newname = pre + dname
            self._check_free_symbol_name(newname, "displacement")
            dsym = sp.Symbol(sanitize(newname), real=True)
            mapping[d.symbol] = dsym
            self._displacements[newname] = Displacement(newname, dsym, pre + d.element, d.doc)
        for pr in sub._probes.values():
            el = pre + pr.element
            nm = f"{pr.var}__{sanitize(el)}"
            if nm not in self._probes:
                self._probes[nm] = Probe(sp.Symbol(nm, real=True), pr.var, el)
            mapping[pr.symbol] = self._probes[nm].symbol
        # elements, with their expressions parsed in the submodel's namespace and rewritten
        for el in sub._elements.values():
            exprs = {}
            for attr, raw in el.expressions().items():
                if raw is None:
                    continue
                local = dict(sub_ns)
                local.update(_law_symbols(el, attr))
                parsed = sub._parse(raw, local, f"{el.label} `{attr}`")
                exprs[attr] = parsed.xreplace(mapping) if isinstance(parsed, sp.Basic) else parsed
            if getattr(el, "state", None):
                exprs["state"] = sanitize(pre) + el.state
            self.add(el.renamed(pre + el.name, exprs))
        for b in sub._bonds:
            self._bonds.append(Bond(pre + b.tail, pre + b.head, pre + b.name))
        # nested submodel ports keep their requirement
        for pname, p in sub._sub_ports.items():
            uses = sub._port_uses.get(pname, 0)
            if uses == 0 and not p.optional:
                self._problems.append(
                    f"port {pre + pname!r} of a nested submodel is not connected inside {sub.name!r}"
                )
        for pname, p in sub._ports.items():
            full = pre + pname
            self._sub_ports[full] = Port(full, pre + p.element, p.optional, p.doc)
            self._port_uses.setdefault(full, 0)
        return SubmodelHandle(self, name, sub)

    # ------------------------------------------------------------------ parsing
    def _namespace(self) -> dict:
        ns = {"t": T}
        for p in self._params.values():
            ns[p.name] = p.symbol
            ns[p.symbol.name] = p.symbol
        for n, s in self._inputs.items():
            ns[n] = s
            ns[s.name] = s
        for d in self._displacements.values():
            ns[d.name] = d.symbol
            ns[d.symbol.name] = d.symbol
        for pr in self._probes.values():
            ns[pr.symbol.name] = pr.symbol
        return ns

    def _parse(self, raw: Any, ns: dict, what: str):
        if raw is None:
            return None
        if isinstance(raw, bool):
            raise ModelError(f"{what}: expected a number or an expression, got {raw!r}")
        if isinstance(raw, (int, float)):
            return parse_expression(raw, ns, what=what)
        if isinstance(raw, sp.Basic):
            # a sympy expression built by the caller: its symbols bind to this graph's by name
            # (a plain Symbol("m") is the parameter m, whatever its assumptions)
            rebind = {s_: ns[s_.name] for s_ in raw.free_symbols
                      if s_.name in ns and isinstance(ns[s_.name], sp.Basic) and ns[s_.name] != s_}
            expr = raw.xreplace(rebind) if rebind else raw
        elif isinstance(raw, str):
            expr = parse_expression(
                raw, ns, what=what,
                unknown=lambda n: (f"unknown parameter {n!r}; declare it with "
                                   f"graph.param({n!r}, default)"))
        else:
            raise ModelError(f"{what}: expected a number, parameter name or sympy expression, got {raw!r}")
        known = set(ns.values())
        unknown = sorted(s.name for s in expr.free_symbols if s not in known)
        if unknown:
            names = ", ".join(repr(u) for u in unknown)
            raise ModelError(
                f"{what}: unknown parameter {names} in {raw!s}; declare it with "
                f"graph.param({unknown[0]!r}, default){_suggest(unknown[0], [k for k in ns if k != 't'])}"
            )
        return expr

    # ------------------------------------------------------------------ validation
    def _incidence(self) -> dict:
        inc: dict[str, list] = {n: [] for n in self._elements}
        for i, b in enumerate(self._bonds):
            inc[b.tail].append((i, -1))
            inc[b.head].append((i, +1))
        return inc

    def problems(self) -> list[str]:
        """Every problem of the graph as it stands, one message each (empty when valid)."""
        probs = list(self._problems)
        inc = self._incidence()
        ns = self._namespace()
        for name, el in self._elements.items():
            bonds = inc[name]
            desc = ", ".join(f"bond {i}" for i, _ in bonds) or "no bonds"
            if el.kind in ONE_PORT_KINDS and len(bonds) != 1:
                probs.append(
                    f"{el.label}: a one-port element needs exactly one bond, has {len(bonds)} ({desc}); "
                    + ("bond it to a junction" if not bonds else "join its bonds at a junction instead")
                )
            elif el.kind in TWO_PORT_KINDS:
                ins = [i for i, s in bonds if s > 0]
                outs = [i for i, s in bonds if s < 0]
                if len(ins) != 1 or len(outs) != 1:
                    probs.append(
                        f"{el.label}: a two-port needs one bond in (port 0) and one bond out (port 1), "
                        f"has {len(ins)} in and {len(outs)} out ({desc}); reverse or add a bond"
                    )
            elif el.kind in JUNCTION_KINDS and len(bonds) < 2:
                probs.append(
                    f"{el.label}: a junction needs at least two bonds, has {len(bonds)} ({desc}); "
                    f"remove it or connect it"
                )
            for attr, raw in el.expressions().items():
                if raw is None:
                    continue
                local = dict(ns)
                local.update(_law_symbols(el, attr))
                try:
                    expr = self._parse(raw, local, f"{el.label} `{attr}`")
                except ModelError as err:
                    probs.append(str(err))
                    continue
                if el.kind in ("TF", "GY") and attr == "modulus":
                    moving = {T} | {d.symbol for d in self._displacements.values()} | {
                        p.symbol for p in self._probes.values()} | set(self._inputs.values())
                    if expr.free_symbols & moving:
                        probs.append(
                            f"{el.label}: its modulus {expr} depends on time or states; "
                            f"use {'MTF' if el.kind == 'TF' else 'MGY'} for a modulated modulus"
                        )
        for full, p in self._sub_ports.items():
            if self._port_uses.get(full, 0) == 0 and not p.optional:
                probs.append(
                    f"port {full!r}: dangling (not connected); bond it to another element, or "
                    f"declare it optional in the submodel"
                )
        for d in self._displacements.values():
            el = self._elements.get(d.element)
            if el is None:
                probs.append(f"displacement {d.name!r}: no element {d.element!r}")
            elif not (el.kind in ONE_PORT_KINDS or el.kind == "1"):
                probs.append(
                    f"displacement {d.name!r}: integrates the flow of {el.label}, which has no single "
                    f"flow; name a one-port element or a 1-junction"
                )
        for pr in self._probes.values():
            el = self._elements.get(pr.element)
            ok = el is not None and (
                el.kind in ONE_PORT_KINDS or (el.kind == "1" and pr.var == "f") or (el.kind == "0" and pr.var == "e")
            )
            if not ok:
                what = el.label if el is not None else repr(pr.element)
                probs.append(
                    f"{'flow' if pr.var == 'f' else 'effort'}_of({pr.element!r}): {what} has no single "
                    f"{'flow' if pr.var == 'f' else 'effort'}; name a one-port element or a "
                    f"{'1' if pr.var == 'f' else '0'}-junction"
                )
        # symbol-name collisions (after sanitising dots)
        seen: dict[str, str] = {}
        for label, nm in (
            [(f"parameter {p.name!r}", p.symbol.name) for p in self._params.values()]
            + [(f"input {n!r}", s.name) for n, s in self._inputs.items()]
            + [(f"displacement {d.name!r}", d.symbol.name) for d in self._displacements.values()]
        ):
            if nm in seen:
                probs.append(f"{label} and {seen[nm]} both become the symbol {nm!r}; rename one")
            seen[nm] = label
        if not self._elements:
            probs.append(f"graph {self.name!r} has no elements")
        return probs

    def validate(self) -> None:
        """Raise :class:`ValidationError` listing every problem at once; return None if valid."""
        probs = self.problems()
        if probs:
            raise ValidationError(probs)

    def freeze(self) -> "FrozenGraph":
        """Validate and return the immutable, numbered form of this graph."""
        self.validate()
        ns = self._namespace()
        names = list(self._elements)
        index = {n: i for i, n in enumerate(names)}
        elements = []
        for el in self._elements.values():
            exprs = {}
            for attr, raw in el.expressions().items():
                if raw is None:
                    continue
                local = dict(ns)
                local.update(_law_symbols(el, attr))
                exprs[attr] = self._parse(raw, local, f"{el.label} `{attr}`")
            elements.append(el.renamed(el.name, exprs))
        bonds = tuple((index[b.tail], index[b.head]) for b in self._bonds)
        bond_names = tuple(b.name for b in self._bonds)
        incidence = [[] for _ in names]
        for i, (t, h) in enumerate(bonds):
            incidence[t].append((i, -1))
            incidence[h].append((i, +1))
        params = []
        for p in self._params.values():
            d = p.default
            if d is not None and not isinstance(d, (int, float)):
                d = self._parse(d, ns, f"parameter {p.name!r} default")
            params.append(Param(p.name, p.symbol, d, p.doc, p.unit))
        return FrozenGraph(
            name=self.name,
            elements=tuple(elements),
            bonds=bonds,
            bond_names=bond_names,
            incidence=tuple(tuple(x) for x in incidence),
            params=tuple(params),
            inputs=tuple(self._inputs.values()),
            displacements=tuple(
                (d.symbol, index[d.element], d.name) for d in self._displacements.values()
            ),
            probes=tuple((pr.symbol, pr.var, index[pr.element]) for pr in self._probes.values()),
        )

    # ------------------------------------------------------------------ conveniences
    @property
    def elements(self) -> dict:
        return dict(self._elements)

    @property
    def bonds(self) -> list:
        return list(self._bonds)

    def symbol(self, name: str) -> sp.Symbol:
        """The symbol of a parameter, input or displacement by its (namespaced) name."""
        ns = self._namespace()
        if name not in ns:
            raise ModelError(f"graph {self.name!r}: no parameter, input or displacement {name!r}{_suggest(name, ns)}")
        return ns[name]

    def __repr__(self) -> str:
        return f"BondGraph({self.name!r}, {len(self._elements)} elements, {len(self._bonds)} bonds)"


def _law_symbols(el: Element, attr: str) -> dict:
    """Local symbols a constitutive law may use: ``p`` (I), ``q`` (C), ``f``/``e`` (R)."""
    if attr == "law":
        if el.kind == "I":
            return {"p": sp.Symbol("p", real=True)}
        if el.kind == "C":
            return {"q": sp.Symbol("q", real=True)}
        if el.kind == "R":
            return {"f": sp.Symbol("f", real=True)}
    if attr == "conductance_law":
        return {"e": sp.Symbol("e", real=True)}
    return {}


LAW_SYMBOLS = {
    "p": sp.Symbol("p", real=True),
    "q": sp.Symbol("q", real=True),
    "f": sp.Symbol("f", real=True),
    "e": sp.Symbol("e", real=True),
}


@dataclass
class SubmodelHandle:
    """What :meth:`BondGraph.add_submodel` returns: names inside the instance."""

    graph: BondGraph
    name: str
    sub: BondGraph

    def __getitem__(self, local: str) -> str:
        """The full name of a port or element of this instance: ``h["O1_x"] -> "thigh.O1_x"``."""
        full = f"{self.name}.{local}"
        if full in self.graph._sub_ports or full in self.graph._elements:
            return full
        raise ModelError(
            f"submodel {self.name!r}: no port or element {local!r}"
            f"{_suggest(local, list(self.sub._ports) + list(self.sub._elements))}"
        )

    def symbol(self, local: str) -> sp.Symbol:
        """The symbol of one of its parameters, inputs or displacements."""
        return self.graph.symbol(f"{self.name}.{local}")


@dataclass(frozen=True)
class FrozenGraph:
    """An immutable, validated bond graph with integer-numbered elements and bonds.

    Attributes
    ----------
    elements : tuple of Element
        Expressions parsed into sympy.
    bonds : tuple of (int, int)
        ``(tail, head)`` element indices, power from tail to head.
    incidence : tuple of tuple of (bond, sign)
        Per element, its bonds with ``+1`` for a bond pointing in, ``-1`` out.
    params, inputs, displacements, probes
        Declarations, in declaration order.
    """

    name: str
    elements: tuple
    bonds: tuple
    bond_names: tuple
    incidence: tuple
    params: tuple
    inputs: tuple
    displacements: tuple
    probes: tuple = ()
    _index: dict = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "_index", {e.name: i for i, e in enumerate(self.elements)})

    @property
    def n_bonds(self) -> int:
        return len(self.bonds)

    @property
    def n_elements(self) -> int:
        return len(self.elements)

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise ModelError(
                f"graph {self.name!r}: no element {name!r}{_suggest(name, self._index)}"
            ) from None

    def bond_label(self, b: int) -> str:
        t, h = self.bonds[b]
        return f"bond {b} ({self.elements[t].label} -> {self.elements[h].label})"

    def other_end(self, b: int, el: int) -> int:
        t, h = self.bonds[b]
        return h if t == el else t

    def __repr__(self) -> str:
        return f"FrozenGraph({self.name!r}, {self.n_elements} elements, {self.n_bonds} bonds)"
