"""Model files: a :class:`~mechanisms.mechanism.Mechanism` written as TOML, or a Python builder.

A model file is read with the standard library's :mod:`tomllib` (TOML 1.0);
the format is documented in ``docs/model-files.md``. Reading one never runs
code: every expression is parsed by :func:`bondgraph.expressions.parse_expression`
(an ast whitelist that never evaluates), every name is checked by
:func:`bondgraph.expressions.check_identifier`, and every field is checked
against the schema below. Errors name the file, the field (``joints[2].b``)
and its line.

A Python builder reference ``path/to/module.py:function`` imports that file and
calls ``function()``, which must return a :class:`Mechanism`: this **runs the
user's Python code**, deliberately, unlike a TOML file.

>>> from mechanisms.model_file import load_model
>>> m = load_model("leg_models/examples/fourbar.toml")   # doctest: +SKIP
"""

from __future__ import annotations

import difflib
import importlib.util
import re
import sys
import tomllib
from pathlib import Path

from bondgraph.errors import ModelError
from bondgraph.files import read_input

from .hybrid_file import read as read_hybrid
from .mechanism import (
    Body,
    Contact,
    Damper,
    Event,
    Force,
    InitialState,
    Joint,
    Mechanism,
    Parameter,
    Spring,
    SpringLeg,
    Torque,
    UnilateralContact,
)

__all__ = ["load_model", "read_model_file", "parse_model_text", "load_builder", "SCHEMA"]

#: The fields of every table of a model file: name -> (kind, description).
SCHEMA = {
    "top": {
        "name": ("str", "the model's name"),
        "description": ("str", "one line on what it is"),
        "gravity": ("expr", "gravity g along -y (m/s^2), default 9.81"),
        "parameters": ("table", "parameter -> default (number or expression), or "
                                "{ value, unit, doc }"),
        "inputs": ("list", "names of external inputs"),
        "drivers": ("list", "bodies (or coordinates) that must be independent"),
        "ground": ("table", "ground point -> [x, y]"),
        "bodies": ("table", "body name -> body"),
        "joints": ("array", "joints"),
        "springs": ("array", "springs"),
        "dampers": ("array", "dampers"),
        "torques": ("array", "torques and motors"),
        "forces": ("array", "forces at points"),
        "contacts": ("array", "point-ground contacts (bilateral springs to an anchor)"),
        "unilateral_contacts": ("array", "points against a ground line (push, never pull)"),
        "spring_legs": ("array", "massless spring legs (flight angle, stance pivot)"),
        "hybrid": ("table", "hybrid phase name -> modes and transitions"),
        "sections": ("table", "Poincare section name -> what a return map removes"),
        "outputs": ("table", "output name -> expression"),
        "events": ("table", "event name -> event"),
        "initial": ("table", "initial state name -> initial state"),
        "parameter_sets": ("table", "set name -> { parameter = number }"),
    },
    "parameter": {"value": ("expr", "default"), "unit": ("str", "unit"), "doc": ("str", "text")},
    "body": {
        "mass": ("expr", "mass (kg)"),
        "inertia": ("expr", "inertia about the centre of mass (kg m^2), or \"slender\""),
        "points": ("table", "point -> [x, y] in the body frame"),
        "com": ("pair", "centre of mass in the body frame"),
        "rotates": ("bool", "false: the body only translates"),
        "angle": ("expr", "the fixed angle of a body that does not rotate"),
    },
    "joint": {
        "a": ("str", "\"body.point\""), "b": ("str", "\"body.point\" or \"ground.point\""),
        "type": ("str", "\"revolute\" (default) or \"prismatic\""),
        "name": ("str", "the joint's name"),
        "axis": ("pair", "prismatic: the sliding direction in b's frame"),
        "angle": ("expr", "prismatic: theta_a - theta_b"),
    },
    "spring": {
        "name": ("str", ""), "joint": ("str", "a revolute joint"),
        "between": ("list", "two points"), "stiffness": ("expr", ""), "law": ("expr", "in q"),
        "rest": ("expr", "rest angle or length"), "state": ("str", "state name (joint springs)"),
    },
    "damper": {
        "name": ("str", ""), "joint": ("str", ""), "between": ("list", ""),
        "damping": ("expr", ""), "law": ("expr", "in f"),
    },
    "torque": {"name": ("str", ""), "joint": ("str", ""), "body": ("str", ""),
               "torque": ("expr", "N m")},
    "force": {"name": ("str", ""), "point": ("str", ""), "fx": ("expr", "N"), "fy": ("expr", "N")},
    "contact": {
        "name": ("str", ""), "point": ("str", ""), "stiffness": ("expr", ""),
        "damping": ("expr", ""), "law": ("expr", "in q"), "damper_law": ("expr", "in f"),
        "anchor": ("pair", "world position"),
    },
    "event": {"expression": ("expr", ""), "terminal": ("bool", ""), "direction": ("int", "")},
    "unilateral_contact": {
        "name": ("str", ""), "point": ("str", "\"body.P\""),
        "height": ("expr", "the ground line's height at x = 0 (m)"),
        "slope": ("expr", "the ground line's angle, descending in +x (rad)"),
        "stiffness": ("expr", "N/m"), "damping": ("expr", "N s/m"),
        "law": ("expr", "normal force in q (penetration) and f (its rate)"),
        "friction": ("str", "\"none\", \"coulomb\" or \"stick\""),
        "mu": ("expr", "Coulomb coefficient"), "slip_speed": ("expr", "m/s"),
        "tangential_stiffness": ("expr", "N/m"), "tangential_damping": ("expr", "N s/m"),
    },
    "spring_leg": {
        "name": ("str", ""), "point": ("str", "\"body.P\": where the leg is hinged"),
        "rest": ("expr", "rest length (m)"), "stiffness": ("expr", "N/m"),
        "law": ("expr", "force in q = L - rest"), "damping": ("expr", "N s/m"),
        "angle": ("expr", "angle of attack in flight (rad from the horizontal)"),
        "height": ("expr", "ground line height (m)"), "slope": ("expr", "ground line angle"),
    },
}

_ARRAYS = {"joints": ("joint", Joint), "springs": ("spring", Spring), "dampers": ("damper", Damper),
           "torques": ("torque", Torque), "forces": ("force", Force),
           "contacts": ("contact", Contact),
           "unilateral_contacts": ("unilateral_contact", UnilateralContact),
           "spring_legs": ("spring_leg", SpringLeg)}


# ---------------------------------------------------------------------- line numbers
class _LineMap:
    """Scan TOML text (already validated by tomllib) for the line of every key path."""

    def __init__(self, text: str):
        self.s = text
        self.i = 0
        self.line = 1
        self.map: dict = {}
        self.aot: dict = {}

    def peek(self, k=0):
        j = self.i + k
        return self.s[j] if j < len(self.s) else ""

    def adv(self, n=1):
        for _ in range(n):
            if self.i < len(self.s) and self.s[self.i] == "\n":
                self.line += 1
            self.i += 1

    def ws(self, newlines=False):
        while self.i < len(self.s):
            c = self.s[self.i]
            if c in " \t\r" or (newlines and c == "\n"):
                self.adv()
            elif c == "#":
                while self.i < len(self.s) and self.s[self.i] != "\n":
                    self.adv()
            else:
                break

    def key(self):
        parts = []
        while True:
            self.ws()
            c = self.peek()
            if c in "\"'":
                parts.append(self.string())
            else:
                j = self.i
                while self.i < len(self.s) and (self.s[self.i].isalnum() or self.s[self.i] in "_-"):
                    self.adv()
                parts.append(self.s[j:self.i])
            self.ws()
            if self.peek() == ".":
                self.adv()
                continue
            return parts

    def string(self):
        q = self.peek()
        if self.s.startswith(q * 3, self.i):
            self.adv(3)
            j = self.i
            while self.i < len(self.s) and not self.s.startswith(q * 3, self.i):
                if q == '"' and self.s[self.i] == "\\":
                    self.adv()
                self.adv()
            out = self.s[j:self.i]
            self.adv(3)
            while self.peek() == q:  # up to two quotes may end the string
                self.adv()
            return out
        self.adv()
        j = self.i
        while self.i < len(self.s) and self.s[self.i] != q:
            if q == '"' and self.s[self.i] == "\\":
                self.adv()
            self.adv()
        out = self.s[j:self.i]
        self.adv()
        return out

    def value(self, path):
        c = self.peek()
        if c in "\"'":
            self.string()
        elif c == "[":
            self.adv()
            k = 0
            while True:
                self.ws(True)
                if self.peek() == "]":
                    self.adv()
                    return
                sub = f"{path}[{k}]"
                self.map.setdefault(sub, self.line)
                self.value(sub)
                k += 1
                self.ws(True)
                if self.peek() == ",":
                    self.adv()
        elif c == "{":
            self.adv()
            while True:
                self.ws()
                if self.peek() == "}":
                    self.adv()
                    return
                parts = self.key()
                sub = ".".join([path, *parts]) if path else ".".join(parts)
                self.map.setdefault(sub, self.line)
                self.ws()
                self.adv()  # '='
                self.ws()
                self.value(sub)
                self.ws()
                if self.peek() == ",":
                    self.adv()
        else:
            while self.i < len(self.s) and self.s[self.i] not in ",]}\n#":
                self.adv()

    def resolve(self, parts, aot=False):
        out = ""
        for k, part in enumerate(parts):
            out = f"{out}.{part}" if out else part
            last = k == len(parts) - 1
            if aot and last:
                n = self.aot.get(out, 0)
                self.aot[out] = n + 1
                out = f"{out}[{n}]"
            elif out in self.aot:
                out = f"{out}[{self.aot[out] - 1}]"
        return out

    def run(self) -> dict:
        table = ""
        while True:
            self.ws(True)
            if self.i >= len(self.s):
                return self.map
            if self.peek() == "[":
                aot = self.peek(1) == "["
                self.adv(2 if aot else 1)
                parts = self.key()
                self.adv(2 if aot else 1)
                table = self.resolve(parts, aot)
                self.map.setdefault(table, self.line)
            else:
                parts = self.key()
                path = ".".join([table, *parts]) if table else ".".join(parts)
                self.map.setdefault(path, self.line)
                self.ws()
                self.adv()  # '='
                self.ws()
                self.value(path)
            while self.i < len(self.s) and self.s[self.i] != "\n":
                self.adv()


def line_map(text: str) -> dict:
    """``{field path: line}`` of a TOML text (``{}`` if the scan fails)."""
    try:
        return _LineMap(text).run()
    except (IndexError, ValueError):
        return {}


# ---------------------------------------------------------------------- reading
class _Reader:
    def __init__(self, source: str, lines: dict):
        self.source = source
        self.lines = lines

    def where(self, path):
        p = path
        while p:
            if p in self.lines:
                return f"{self.source}:{self.lines[p]}: `{path}`"
            cut = max(p.rfind("."), p.rfind("["))
            p = p[:cut] if cut > 0 else ""
        return f"{self.source}: `{path}`"

    def err(self, path, msg):
        return ModelError(f"{self.where(path)}: {msg}")

    def fields(self, d, kind, path, extra=()):
        if not isinstance(d, dict):
            raise self.err(path, f"expected a table, got {_kind(d)}")
        schema = SCHEMA[kind]
        for k in d:
            if k not in schema and k not in extra:
                close = difflib.get_close_matches(k, list(schema), n=2)
                hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
                raise self.err(f"{path}.{k}" if path else k,
                               f"unknown field{hint}; the fields here are: {', '.join(schema)}")
        for k, v in d.items():
            if k in schema:
                self.check(v, schema[k][0], f"{path}.{k}" if path else k)
        return d

    def check(self, v, kind, path):
        ok = {
            "str": isinstance(v, str),
            "expr": isinstance(v, str) or (isinstance(v, (int, float)) and not isinstance(v, bool)),
            "bool": isinstance(v, bool),
            "int": isinstance(v, int) and not isinstance(v, bool),
            "table": isinstance(v, dict),
            "array": isinstance(v, list) and all(isinstance(x, dict) for x in v),
            "list": isinstance(v, list),
            "pair": isinstance(v, list) and len(v) == 2,
        }[kind]
        if not ok:
            want = {"str": "a string", "expr": "a number or an expression string",
                    "bool": "true or false", "int": "an integer", "table": "a table",
                    "array": "an array of tables ([[...]] or [{...}, ...])",
                    "list": "an array", "pair": "a pair [x, y]"}[kind]
            raise self.err(path, f"expected {want}, got {_kind(v)}")
        if kind == "pair":
            for i, x in enumerate(v):
                self.check(x, "expr", f"{path}[{i}]")

    def mechanism(self, doc: dict) -> Mechanism:
        self.fields(doc, "top", "")
        if "name" not in doc:
            raise ModelError(f"{self.source}: the model file needs a top-level `name = \"...\"`")
        params = {}
        for k, v in doc.get("parameters", {}).items():
            path = f"parameters.{k}"
            if isinstance(v, dict):
                self.fields(v, "parameter", path)
                if "value" not in v:
                    raise self.err(path, "a parameter table needs `value`")
                params[k] = Parameter(k, v["value"], v.get("unit", ""), v.get("doc", ""), path)
            else:
                self.check(v, "expr", path)
                params[k] = Parameter(k, v, path=path)
        ground = {}
        for k, v in doc.get("ground", {}).items():
            self.check(v, "pair", f"ground.{k}")
            ground[k] = tuple(v)
        bodies = []
        for k, v in doc.get("bodies", {}).items():
            path = f"bodies.{k}"
            self.fields(v, "body", path)
            pts = {}
            for p, xy in v.get("points", {}).items():
                self.check(xy, "pair", f"{path}.points.{p}")
                pts[p] = tuple(xy)
            bodies.append(Body(k, mass=v.get("mass", 0.0), inertia=v.get("inertia", 0.0),
                               points=pts, com=tuple(v["com"]) if "com" in v else None,
                               rotates=v.get("rotates", True), angle=v.get("angle", 0.0),
                               path=path))
        parts = {}
        for key, (kind, cls) in _ARRAYS.items():
            lst = []
            for i, v in enumerate(doc.get(key, [])):
                path = f"{key}[{i}]"
                self.fields(v, kind, path)
                kw = dict(v)
                for req in {"joint": ("a", "b"), "torque": ("torque",), "force": ("point",),
                            "contact": ("point",), "unilateral_contact": ("point",),
                            "spring_leg": ("point",)}.get(kind, ()):
                    if req not in kw:
                        raise self.err(path, f"a {kind} needs `{req}`")
                for pair in ("axis", "anchor"):
                    if pair in kw:
                        kw[pair] = tuple(kw[pair])
                if "between" in kw:
                    kw["between"] = tuple(kw["between"])
                lst.append(cls(**kw, path=path))
            parts[key] = lst
        events = []
        for k, v in doc.get("events", {}).items():
            path = f"events.{k}"
            self.fields(v, "event", path)
            if "expression" not in v:
                raise self.err(path, "an event needs `expression`")
            events.append(Event(k, v["expression"], v.get("terminal", True), v.get("direction", 0),
                                path))
        initial = []
        for k, v in doc.get("initial", {}).items():
            path = f"initial.{k}"
            if not isinstance(v, dict):
                raise self.err(path, f"expected a table, got {_kind(v)}")
            values, assembly, guess = {}, {}, {}
            for name, x in v.items():
                if name == "assembly":
                    self.check(x, "table", f"{path}.assembly")
                    for jn, mode in x.items():
                        self.check(mode, "str", f"{path}.assembly.{jn}")
                    assembly = dict(x)
                elif name == "guess":
                    self.check(x, "table", f"{path}.guess")
                    for c, gv in x.items():
                        self.check(gv, "expr", f"{path}.guess.{c}")
                    guess = dict(x)
                else:
                    self.check(x, "expr", f"{path}.{name}")
                    values[name] = x
            initial.append(InitialState(k, values, assembly, guess, path))
        outputs = {}
        for k, v in doc.get("outputs", {}).items():
            self.check(v, "expr", f"outputs.{k}")
            outputs[k] = v
        psets = {}
        for k, v in doc.get("parameter_sets", {}).items():
            self.check(v, "table", f"parameter_sets.{k}")
            psets[k] = dict(v)
        for key in ("inputs", "drivers"):
            for i, x in enumerate(doc.get(key, [])):
                self.check(x, "str", f"{key}[{i}]")
        hybrid, sections = read_hybrid(self, doc)
        return Mechanism(
            doc["name"], description=doc.get("description", ""), parameters=params,
            inputs=doc.get("inputs", ()), gravity=doc.get("gravity", 9.81), ground=ground,
            bodies=bodies, joints=parts["joints"], springs=parts["springs"],
            dampers=parts["dampers"], torques=parts["torques"], forces=parts["forces"],
            contacts=parts["contacts"], outputs=outputs, events=events, initial_states=initial,
            parameter_sets=psets, drivers=doc.get("drivers", ()), source=self.source,
            locations=self.lines, unilateral_contacts=parts["unilateral_contacts"],
            spring_legs=parts["spring_legs"], hybrid=hybrid, sections=sections)


def _kind(v) -> str:
    if isinstance(v, bool):
        return f"the boolean {str(v).lower()}"
    if isinstance(v, (int, float)):
        return f"the number {v!r}"
    if isinstance(v, str):
        return f"the string {v[:40]!r}"
    if isinstance(v, list):
        shown = ", ".join(repr(x) if not isinstance(x, (list, dict)) else "..." for x in v[:4])
        more = ", ..." if len(v) > 4 else ""
        return f"an array of {len(v)} value{'' if len(v) == 1 else 's'} [{shown}{more}]"
    if isinstance(v, dict):
        return "a table"
    return type(v).__name__


def _inline_table_hint(text: str, line: int | None) -> str:
    """The rule when an inline table ``{ ... }`` is left open at the end of a line."""
    if line is None:
        return ""
    lines = text.splitlines()
    for k in range(max(line - 2, 0), min(line, len(lines))):
        src = lines[k].split("#", 1)[0]
        depth = 0
        for ch in src:
            depth += {"{": 1, "}": -1}.get(ch, 0)
        if depth > 0:
            return (f"; line {k + 1} opens an inline table {{ ... }} that it does not close: in "
                    "TOML an inline table must be written on one line (or use a [section] "
                    "table, e.g. [bodies.NAME] with one key per line)")
    return ""


def parse_model_text(text: str, source: str = "<model>") -> Mechanism:
    """A :class:`Mechanism` from the text of a TOML model file (`source` names it in messages)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = re.search(r"line (\d+)", str(err))
        line = f"{m.group(1)}:" if m else ""
        hint = _inline_table_hint(text, int(m.group(1)) if m else None)
        raise ModelError(f"{source}:{line} TOML syntax error: {err}{hint}") from None
    return _Reader(source, line_map(text)).mechanism(doc)


def read_model_file(path) -> Mechanism:
    """A :class:`Mechanism` from a TOML model file (never runs code)."""
    text = read_input(path, "model file")  # a regular UTF-8 file of at most 16 MiB
    return parse_model_text(text, str(path))


def load_builder(ref: str) -> Mechanism:
    """Import ``path/to/module.py`` and call ``function()`` from ``"path/to/module.py:function"``.

    This runs the user's Python code (it is a program, unlike a TOML file).
    The function must return a :class:`Mechanism`.
    """
    path, sep, func = ref.rpartition(":")
    if not sep or not path.endswith(".py") or not func.isidentifier():
        raise ModelError(f"builder {ref!r}: expected \"path/to/module.py:function\"")
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"builder {ref!r}: no such file {path!r}")
    modname = "bondleg_user_model_" + re.sub(r"\W", "_", str(p.resolve()))
    spec = importlib.util.spec_from_file_location(modname, p)
    if spec is None or spec.loader is None:
        raise ModelError(f"builder {ref!r}: {path!r} cannot be imported as a Python module")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    try:
        spec.loader.exec_module(mod)
    except ModelError:
        raise
    except Exception as err:  # the user's code: report, do not crash with a traceback
        sys.modules.pop(modname, None)
        raise ModelError(f"builder {ref!r}: importing {path!r} raised {type(err).__name__}: "
                         f"{err}") from err
    fn = getattr(mod, func, None)
    if not callable(fn):
        names = [n for n in dir(mod) if callable(getattr(mod, n)) and not n.startswith("_")]
        close = difflib.get_close_matches(func, names, n=2)
        hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
        raise ModelError(f"builder {ref!r}: {path!r} has no function {func!r}{hint}")
    try:
        out = fn()
    except ModelError:
        raise
    except Exception as err:
        raise ModelError(f"builder {ref!r}: {func}() raised {type(err).__name__}: {err}") from err
    if not isinstance(out, Mechanism):
        raise ModelError(f"builder {ref!r}: {func}() returned {type(out).__name__}, not a "
                         f"mechanisms.mechanism.Mechanism")
    if out.source is None:
        out.source = str(p)
    return out


def load_model(ref) -> Mechanism:
    """A mechanism from a model file (``*.toml``) or a builder (``module.py:function``)."""
    s = str(ref)
    if ".py:" in s:
        return load_builder(s)
    if s.endswith(".toml"):
        return read_model_file(s)
    raise ModelError(f"model {s!r}: give a TOML model file (path ending in .toml) or a Python "
                     f"builder \"path/to/module.py:function\"")
