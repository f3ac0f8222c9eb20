"""Bond-graph elements.

Every element has a name (given by the caller, unique in its graph) and a kind.
Parameters and moduli are given as numbers, parameter names (strings, parsed in
the graph's namespace when the graph is frozen) or sympy expressions.

Sign conventions (power orientation of the attached bond):

- one-port passive elements (C, I, R) see effort ``e`` and flow ``f`` with the
  power ``e f`` *into* the element; when the bond points away, the element's
  flow is ``-f_bond``.
- sources (Se, Sf) see ``e f`` as power *out of* the source; ``Se`` imposes
  ``e_bond = E``; ``Sf`` imposes the element flow ``F``.
- two-ports take power in on port 0 and give it out on port 1: the bond that
  points *into* the element is port 0, the bond that points *out* is port 1.
  ``TF``: ``e0 = n e1``, ``f1 = n f0``. ``GY``: ``e0 = r f1``, ``e1 = r f0``.
- junctions: a bond pointing into the junction counts ``+1``, out ``-1``.
  ``0``: common effort, ``sum(sign f) = 0``. ``1``: common flow,
  ``sum(sign e) = 0``.

Constitutive relations::

    I (linear)   p = m f                 state v = f ("flow" form, m v' = e)
                                         or p ("momentum" form, p' = e, f = p/m)
    I (law)      f = phi(p)              momentum form, integral causality only
    C (linear)   e = q / c  or  e = k q  state q, q' = f
    C (law)      e = phi(q)
    R (linear)   e = r f
    R (law)      e = phi(f) (resistance form) or f = psi(e) (conductance form)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .errors import ModelError

__all__ = [
    "Element",
    "Se",
    "Sf",
    "C",
    "I",
    "R",
    "TF",
    "GY",
    "MTF",
    "MGY",
    "ZeroJunction",
    "OneJunction",
    "Zero",
    "One",
    "STORAGE_KINDS",
    "JUNCTION_KINDS",
    "TWO_PORT_KINDS",
]

STORAGE_KINDS = ("C", "I")
JUNCTION_KINDS = ("0", "1")
TWO_PORT_KINDS = ("TF", "GY", "MTF", "MGY")
ONE_PORT_KINDS = ("Se", "Sf", "C", "I", "R")


def _check_name(name: Any, kind: str) -> str:
    if not isinstance(name, str) or not name:
        raise ModelError(f"{kind} element: name must be a non-empty string, got {name!r}")
    bad = [ch for ch in name if not (ch.isascii() and (ch.isalnum() or ch in "._"))]
    if bad or name[0].isdigit() or name.startswith(".") or name.endswith(".") or ".." in name:
        raise ModelError(
            f"{kind} {name[:60]!r}: names may use ASCII letters, digits, '_' and '.' (as a "
            f"namespace separator), and may not start with a digit; rename it"
        )
    return name


@dataclass(frozen=True)
class Element:
    """Base class: an element of a bond graph.

    Attributes
    ----------
    name : str
    kind : str
        One of ``Se Sf C I R TF GY MTF MGY 0 1``.
    """

    name: str

    kind = "?"

    def __post_init__(self):
        _check_name(self.name, self.kind)
        state = getattr(self, "state", None)
        if state is not None:
            from .expressions import check_identifier

            check_identifier(state, f"{self.kind} {self.name!r}: `state`")

    @property
    def label(self) -> str:
        return f"{self.kind} {self.name!r}"

    @property
    def is_junction(self) -> bool:
        return self.kind in JUNCTION_KINDS

    @property
    def is_two_port(self) -> bool:
        return self.kind in TWO_PORT_KINDS

    @property
    def is_storage(self) -> bool:
        return self.kind in STORAGE_KINDS

    def expressions(self) -> dict:
        """Expression-valued attributes (name -> raw value) to be parsed at freeze."""
        return {}

    def renamed(self, name: str, exprs: dict) -> "Element":
        """A copy with a new name and parsed/rewritten expression attributes."""
        kw = {f: getattr(self, f) for f in self.__dataclass_fields__}
        kw["name"] = name
        kw.update(exprs)
        return type(self)(**kw)


@dataclass(frozen=True)
class Se(Element):
    """Effort source: ``e = effort`` (a number, parameter, input, or expression of t, states, flows)."""

    effort: Any = 0

    kind = "Se"

    def expressions(self):
        return {"effort": self.effort}


@dataclass(frozen=True)
class Sf(Element):
    """Flow source: element flow ``f = flow``."""

    flow: Any = 0

    kind = "Sf"

    def expressions(self):
        return {"flow": self.flow}


@dataclass(frozen=True)
class I(Element):  # noqa: E742 - the bond-graph symbol
    """Inertia (inductor, mass).

    Parameters
    ----------
    name : str
    inertance : number, str or sympy.Expr, optional
        Linear law ``p = inertance * f``. Give this or `law`.
    law : str or sympy.Expr, optional
        Nonlinear law ``f = law(p)`` in the symbol ``p`` (momentum form, integral causality).
    state : str, optional
        Name of its state symbol (default ``v_<name>`` in flow form, ``p_<name>`` in momentum form).
    prefer : {None, "state", "dependent"}
        Causality preference: ``"state"`` forces integral causality, ``"dependent"``
        forces derivative causality; None lets SCAP choose (integral preferred).
    form : {"flow", "momentum"}
        Which variable the state is when the element is in integral causality.
        ``"flow"`` keeps the inertance out of every denominator (zeroable).
    """

    inertance: Any = None
    law: Any = None
    state: str | None = None
    prefer: str | None = None
    form: str = "flow"

    kind = "I"

    def __post_init__(self):
        super().__post_init__()
        if (self.inertance is None) == (self.law is None):
            raise ModelError(f"I {self.name!r}: give exactly one of `inertance` or `law`")
        if self.prefer not in (None, "state", "dependent"):
            raise ModelError(
                f"I {self.name!r}: `prefer` must be None, 'state' or 'dependent', got {self.prefer!r}"
            )
        if self.form not in ("flow", "momentum"):
            raise ModelError(f"I {self.name!r}: `form` must be 'flow' or 'momentum', got {self.form!r}")
        if self.law is not None and self.form != "momentum":
            object.__setattr__(self, "form", "momentum")

    def expressions(self):
        return {"inertance": self.inertance, "law": self.law}


@dataclass(frozen=True)
class C(Element):
    """Capacitor (spring, compliance).

    Give exactly one of `compliance` (``e = q / c``), `stiffness` (``e = k q``) or
    `law` (``e = law(q)`` in the symbol ``q``). State: the displacement ``q_<name>``.
    """

    compliance: Any = None
    stiffness: Any = None
    law: Any = None
    state: str | None = None
    prefer: str | None = None

    kind = "C"

    def __post_init__(self):
        super().__post_init__()
        given = [x is not None for x in (self.compliance, self.stiffness, self.law)]
        if sum(given) != 1:
            raise ModelError(
                f"C {self.name!r}: give exactly one of `compliance`, `stiffness` or `law`"
            )
        if self.prefer not in (None, "state", "dependent"):
            raise ModelError(
                f"C {self.name!r}: `prefer` must be None, 'state' or 'dependent', got {self.prefer!r}"
            )

    def expressions(self):
        return {"compliance": self.compliance, "stiffness": self.stiffness, "law": self.law}


@dataclass(frozen=True)
class R(Element):
    """Resistor (damper).

    Give exactly one of `resistance` (``e = r f``), `law` (``e = law(f)`` in the
    symbol ``f``) or `conductance_law` (``f = law(e)`` in the symbol ``e``).
    """

    resistance: Any = None
    law: Any = None
    conductance_law: Any = None

    kind = "R"

    def __post_init__(self):
        super().__post_init__()
        given = [x is not None for x in (self.resistance, self.law, self.conductance_law)]
        if sum(given) != 1:
            raise ModelError(
                f"R {self.name!r}: give exactly one of `resistance`, `law` or `conductance_law`"
            )

    def expressions(self):
        return {
            "resistance": self.resistance,
            "law": self.law,
            "conductance_law": self.conductance_law,
        }


@dataclass(frozen=True)
class TF(Element):
    """Transformer: ``e0 = n e1``, ``f1 = n f0`` (port 0 takes power in).

    The modulus of a ``TF`` must be constant (numbers and parameters); use
    :class:`MTF` for a modulus that depends on states or time.
    """

    modulus: Any = 1

    kind = "TF"

    def expressions(self):
        return {"modulus": self.modulus}


@dataclass(frozen=True)
class MTF(TF):
    """Modulated transformer: a TF whose modulus may depend on states, displacements and t."""

    kind = "MTF"


@dataclass(frozen=True)
class GY(Element):
    """Gyrator: ``e0 = r f1``, ``e1 = r f0`` (port 0 takes power in)."""

    modulus: Any = 1

    kind = "GY"

    def expressions(self):
        return {"modulus": self.modulus}


@dataclass(frozen=True)
class MGY(GY):
    """Modulated gyrator: a GY whose modulus may depend on states, displacements and t."""

    kind = "MGY"


@dataclass(frozen=True)
class ZeroJunction(Element):
    """0-junction: common effort, flows sum to zero (with bond orientation signs)."""

    kind = "0"


@dataclass(frozen=True)
class OneJunction(Element):
    """1-junction: common flow, efforts sum to zero (with bond orientation signs)."""

    kind = "1"


Zero = ZeroJunction
One = OneJunction
