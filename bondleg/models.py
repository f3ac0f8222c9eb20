"""Where models come from: the built-in registry, model files and Python builders.

``resolve_spec(ref)`` turns what ``--model`` takes into a
:class:`bondgraph.model.ModelSpec`:

- a built-in name (``bondleg models`` lists them): ``msd``, ``linkage-leg``, ...;
- ``path/to/module.py:function``: a Python builder returning a ModelSpec or a
  BondGraph (this imports and runs that file: use it for code you trust).

``list_models()`` gives ``(name, description)``; ``get_graph(name)`` and
``get_model(name)`` the graph and derived system of any of them.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from bondgraph.errors import ModelError
from bondgraph.model import NONNEGATIVE, POSITIVE, EventDef, ModelSpec, ParameterSet, Phase

__all__ = ["BUILTINS", "list_models", "resolve_spec", "get_graph", "get_model", "spec_from_graph"]


def _examples(name):
    def build():
        from bondgraph import examples

        return getattr(examples, name.replace("-", "_"))()

    return build


def _msd():
    return ModelSpec("msd", "mass-spring-damper driven by a force", _examples("msd"),
                     bounds={"m": NONNEGATIVE, "k": NONNEGATIVE, "b": NONNEGATIVE},
                     phases={"default": Phase("default", t_end=10.0)},
                     units={"v_mass": "m/s", "q_spring": "m"})


def _rlc():
    return ModelSpec("rlc", "series RLC circuit driven by a voltage", _examples("rlc"),
                     bounds={"L": NONNEGATIVE, "C": POSITIVE, "R": NONNEGATIVE},
                     phases={"default": Phase("default", t_end=10.0)},
                     units={"v_inductor": "A", "q_capacitor": "C"})


def _pendulum():
    return ModelSpec("pendulum", "point-mass pendulum from MTFs on an integrated angle",
                     _examples("pendulum"),
                     bounds={"m": NONNEGATIVE, "l": POSITIVE, "J": NONNEGATIVE, "g": NONNEGATIVE},
                     parameter_sets={"default": ParameterSet(
                         "default", initial_states={"default": {"theta": -1.0}},
                         doc="released 0.57 rad from hanging (theta = -pi/2 hangs at rest)")},
                     phases={"default": Phase("default", t_end=5.0)},
                     units={"omega": "rad/s", "theta": "rad"})


def _two_masses():
    return ModelSpec("two-masses", "two inertias on one 1-junction (derivative causality)",
                     _examples("two_masses"), phases={"default": Phase("default", t_end=1.0)})


def _r_loop():
    return ModelSpec("r-loop", "Se -> 1{R1} -> 0{R2} -> 1{R3, C}: an algebraic loop",
                     _examples("r_loop"), phases={"default": Phase("default", t_end=5.0)})


def _double_pendulum():
    def build():
        from leg_models.double_pendulum import double_pendulum

        return double_pendulum()

    b = {k: POSITIVE for k in ("l1", "l2")}
    b.update({k: NONNEGATIVE for k in ("m1", "m2", "J1", "J2", "g")})
    return ModelSpec(
        "double-pendulum", "two planar rigid bodies, pinned (dependent translations)", build,
        bounds=b, parameter_sets={"default": ParameterSet(
            "default", initial_states={"default": {"link1_theta": -0.5, "link2_theta": -0.2}},
            doc="released from rest, link 1 at -0.5 rad and link 2 at -0.2 rad from +x")},
        phases={"default": Phase("default", t_end=5.0)},
        outputs={"th1": "link1_theta", "th2": "link2_theta - link1_theta"},
        plot=("th1", "th2"), units={"th1": "rad", "th2": "rad"})


def _slip():
    def build():
        from leg_models.slip import build_slip

        return build_slip()

    from leg_models.slip import DEFAULTS, STATE_NAMES, liftoff_event, slip_initial_state

    x0 = dict(zip(STATE_NAMES, slip_initial_state(STATE_NAMES)))
    ev = liftoff_event()
    return ModelSpec(
        "slip", "spring-loaded inverted pendulum in stance (point mass, massless leg spring)", build,
        bounds={"m": NONNEGATIVE, "k": NONNEGATIVE, "L0": POSITIVE, "g": NONNEGATIVE},
        parameter_sets={"default": ParameterSet(
            "default", initial_states={"stance": {k: float(v) for k, v in x0.items()}},
            doc=f"touchdown with the spring at its rest length L0 = {DEFAULTS['L0']} m")},
        phases={"stance": Phase("stance", doc="until the spring force returns to 0 (lift-off)",
                                events={"liftoff": {}}, t_end=1.0, dt=1e-3, x0="stance")},
        events={"liftoff": EventDef(ev["expr"], ev["terminal"], ev["direction"],
                                    "the spring back at its rest length")},
        plot=("x", "y"), units={"x": "m", "y": "m", "body_vx": "m/s", "body_vy": "m/s",
                                "q_spring": "m"})


def _linkage_leg():
    from leg_models.linkage_leg import model_spec

    return model_spec()


#: name -> factory of its ModelSpec, in the order `bondleg models` lists them
BUILTINS = {
    "msd": _msd,
    "rlc": _rlc,
    "pendulum": _pendulum,
    "two-masses": _two_masses,
    "r-loop": _r_loop,
    "double-pendulum": _double_pendulum,
    "slip": _slip,
    "linkage-leg": _linkage_leg,
}

_DESCRIPTIONS = {
    "msd": "mass-spring-damper driven by a force",
    "rlc": "series RLC circuit driven by a voltage",
    "pendulum": "point-mass pendulum from MTFs on an integrated angle",
    "two-masses": "two inertias on one 1-junction (derivative causality)",
    "r-loop": "Se -> 1{R1} -> 0{R2} -> 1{R3, C}: an algebraic loop",
    "double-pendulum": "two planar rigid bodies, pinned (dependent translations)",
    "slip": "spring-loaded inverted pendulum in stance (point mass, massless leg spring)",
    "linkage-leg": "the Linkage Leg: five rigid bodies, closed four-bar, knee spring, toe-ground model",
}


def list_models() -> list:
    """``[(name, description), ...]`` of the built-in models."""
    return [(n, _DESCRIPTIONS[n]) for n in BUILTINS]


def spec_from_graph(graph_or_fn, name: str, source: str, key: str = "") -> ModelSpec:
    """A plain ModelSpec around a BondGraph (or a function building one): no phases or sets."""
    from bondgraph import BondGraph

    if isinstance(graph_or_fn, BondGraph):
        g = graph_or_fn

        def build():
            return g
    else:
        build = graph_or_fn
    return ModelSpec(name, f"bond graph from {source}", build, source=source, key=key)


def _from_python(ref: str) -> ModelSpec:
    import importlib.util

    path_text, _, func = ref.rpartition(":")
    path = Path(path_text)
    if not func.isidentifier():
        raise ModelError(f"`--model {ref}`: after ':' give the builder function's name, e.g. "
                         f"{path_text}:build")
    if not path.is_file():
        raise ModelError(f"`--model {ref}`: no such file {path}")
    text = path.read_bytes()
    mod_name = "bondleg_user_" + hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:12]
    spec = importlib.util.spec_from_file_location(mod_name, path)
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
    except Exception as err:
        raise ModelError(f"`--model {ref}`: importing {path} failed: {type(err).__name__}: {err}") from err
    fn = getattr(mod, func, None)
    if not callable(fn):
        have = [n for n in dir(mod) if callable(getattr(mod, n)) and not n.startswith("_")]
        raise ModelError(f"`--model {ref}`: {path} has no function {func!r}; it has "
                         f"{', '.join(have) or 'none'}")
    try:
        made = fn()
    except Exception as err:
        raise ModelError(f"`--model {ref}`: {func}() raised {type(err).__name__}: {err}") from err
    key = hashlib.sha256(text).hexdigest()
    from bondgraph import BondGraph

    if isinstance(made, ModelSpec):
        from dataclasses import replace

        return replace(made, source=ref, key=made.key + key)
    if isinstance(made, BondGraph):
        return spec_from_graph(fn, made.name, ref, key=key)
    raise ModelError(f"`--model {ref}`: {func}() returned {type(made).__name__}; return a "
                     "bondgraph.BondGraph or a bondgraph.model.ModelSpec")


def resolve_spec(ref: str) -> ModelSpec:
    """The ModelSpec for what ``--model`` takes (see the module docstring)."""
    if not isinstance(ref, str) or not ref:
        raise ModelError(f"`--model`: expected a model name or file, got {ref!r}")
    if ref in BUILTINS:
        return BUILTINS[ref]()
    if ".py:" in ref:
        return _from_python(ref)
    import difflib

    close = difflib.get_close_matches(ref, list(BUILTINS), n=2)
    hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
    raise ModelError(
        f"no built-in model {ref!r}{hint}; `bondleg models` lists them ({', '.join(BUILTINS)}), "
        "or give a Python builder as path/to/module.py:function")


def get_graph(name: str):
    """The bond graph of a model."""
    return resolve_spec(name).build()


def get_model(name: str, simplify: bool | None = None):
    """The derived system of a model (with its named outputs)."""
    from .runtime import load_model

    m = load_model(name)
    if simplify:
        from bondgraph import derive

        from .runtime import with_outputs

        return with_outputs(derive(m.graph(), simplify=True), m.spec.outputs, m.name)
    return m.system()
