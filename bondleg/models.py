"""Where models come from: the built-in registry, model files and Python builders.

``resolve_spec(ref)`` turns what ``--model`` takes into a
:class:`bondgraph.model.ModelSpec`:

- a built-in name (``bondleg models`` lists them): ``msd``, ``linkage-leg``, ...,
  and the shipped example mechanisms ``fourbar``, ``slider-crank``, ``jansen``;
- ``path/to/model.toml``: a planar mechanism written as a model file
  (``docs/model-files.md``; read without running any code);
- ``path/to/equations.json``: the JSON form of ``bondleg equations --format json``
  (read with the safe expression parser);
- ``path/to/module.py:function``: a Python builder returning a ModelSpec, a
  Mechanism, a BondGraph or a DerivedSystem (this imports and runs that file: use
  it for code you trust).

``list_models()`` gives ``(name, description)``; ``get_graph(name)`` and
``get_model(name)`` the graph and derived system of any of them.
"""

from __future__ import annotations

import difflib
import hashlib
import importlib.util
import sys
from dataclasses import replace
from pathlib import Path

from bondgraph.errors import ModelError
from bondgraph.model import NONNEGATIVE, POSITIVE, EventDef, ModelSpec, ParameterSet, Phase
from leg_models.examples import list_examples

__all__ = ["BUILTINS", "list_models", "resolve_spec", "get_graph", "spec_from_graph"]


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
                     units={"omega": "rad/s", "theta": "rad"},
                     energy={"potentials": {"gravity": ("gravity", "m*g*l*sin(theta)",
                                                        ("gravity",))}},
                     geometry=_geometry("pendulum"))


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
        plot=("th1", "th2"), units={"th1": "rad", "th2": "rad"},
        energy={"potentials": {
            "link1.gravity": ("gravity", "m1*g*l1/2*sin(link1_theta)", ("link1.gravity",)),
            "link2.gravity": ("gravity", "m2*g*(l1*sin(link1_theta) + l2/2*sin(link2_theta))",
                              ("link2.gravity",))}},
        geometry=_geometry("double-pendulum"))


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
                                "q_spring": "m"},
        energy={"potentials": {"body.gravity": ("gravity", "m*g*y", ("body.gravity",))}},
        geometry=_geometry("slip"))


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
    """``[(name, description), ...]`` of the built-in models and the example model files."""
    rows = [(n, _DESCRIPTIONS[n]) for n in BUILTINS]
    import tomllib

    for name, path in list_examples().items():
        try:
            desc = str(tomllib.loads(path.read_text(encoding="utf-8")).get("description", ""))
        except (OSError, ValueError):
            desc = ""
        rows.append((name, f"{desc} ({_shown_path(path)})" if desc else _shown_path(path)))
    return rows


def _shown_path(path) -> str:
    """A path relative to the working directory when it is inside it, else as it is."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def spec_from_mechanism(mech, *, key: str = "") -> ModelSpec:
    """The ModelSpec of a planar mechanism (a model file or a builder's Mechanism).

    Its parameter sets are the file's (plus ``default``), each with the file's named
    initial states assembled for the run's parameter values; one phase ``default``
    (give ``--t-end``) with every event of the file; the loop residuals and the
    file's outputs as named outputs; every body's mass and inertia removable. A closed
    chain's drift is held (``loop_hold``, default 2/s, ``--set loop_hold=0`` turns it off;
    see docs/model-files.md).
    """
    known = set(mech.param_defaults)
    memo: dict = {}

    def initial(name):
        def make(values):
            params = {k: float(v) for k, v in values.items() if k in known}
            key_ = (name, tuple(sorted(params.items())))
            if key_ not in memo:
                if len(memo) > 64:
                    memo.clear()
                memo[key_] = {k: float(v) for k, v in mech.initial_state(name, params).items()}
            return memo[key_]
        return make

    names = mech.initial_state_names
    states = {n: initial(n) for n in names}
    sets = {"default": ParameterSet("default", initial_states=states, source=mech.source or "")}
    for k, v in mech.parameter_sets.items():
        sets[k] = ParameterSet(k, values={a: float(b) for a, b in v.items()},
                               initial_states=states, source=mech.source or "")
    removable, bounds = {}, {}
    for body in mech.bodies:
        for suffix in ("m", "J"):
            pn = f"{body.name}_{suffix}"
            if pn in known:
                removable[pn] = (pn,)
                bounds[pn] = NONNEGATIVE
    events = {k: EventDef(v["expr"], bool(v["terminal"]), int(v["direction"]))
              for k, v in mech.events().items()}
    units = mech.units()
    residuals = [k for k in mech.outputs() if k.startswith("loop_")]
    from mechanisms.hybrid_file import hybrid_phases, sections

    hybrid = hybrid_phases(mech)  # the file's hybrid phases; the first is the default phase
    phases = {"default": Phase("default", doc="the mechanism from its initial state (give the "
                               "duration)", x0=names[0]), **hybrid}
    return ModelSpec(
        name=mech.name, description=mech.description or f"planar mechanism {mech.name}",
        build=mech.build_graph, source=mech.source or "builder", key=key,
        parameter_sets=sets, phases=phases, default_phase=next(iter(hybrid), None),
        sections=sections(mech),
        events=events, outputs=mech.outputs(), removable=removable, bounds=bounds,
        state_check=lambda x, v: mech.state_problems(x, v),
        assemble=lambda x, v, given: mech.complete_state(x, v, given),
        plot=tuple(c.name for c in mech.kinematics.coordinates) + tuple(residuals),
        units=dict(units), tolerances=(1e-8, 1e-10),
        transform=(lambda system: mech.stabilise(system)) if mech.loops else None,
        energy=lambda: _mechanism_roles(mech), geometry=_mechanism_geometry(mech),
        diagnose=lambda x, v: mech.undefined_at(x, v))


def _mechanism_roles(mech):
    from mechanisms.energy import energy_roles

    return energy_roles(mech)


def _mechanism_geometry(mech):
    def geometry(values):
        from mechanisms.scene import MechanismGeometry

        return MechanismGeometry(mech, values)

    return geometry


def _geometry(name):
    """The geometry of a built-in model (:mod:`leg_models.scenes`), built when asked for."""
    def geometry(values):
        from leg_models import scenes

        return scenes.BUILTIN[name](values)

    return geometry


def _from_toml(ref: str) -> ModelSpec:
    from mechanisms.model_file import read_model_file

    path = Path(ref)
    mech = read_model_file(path)
    try:
        key = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as err:
        raise ModelError(f"model file {ref!r}: cannot be read ({err.strerror})") from None
    return spec_from_mechanism(mech, key=key)


def _from_json(ref: str) -> ModelSpec:

    from bondgraph import DerivedSystem
    from bondgraph.files import loads_json, read_input

    raw = read_input(ref, "equations file", binary=True)  # a regular file, at most 16 MiB
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ModelError(f"equations file {ref!r}: not UTF-8 text (byte {err.start})") from None
    data = loads_json(text, f"equations file {ref!r}")  # a key twice, NaN, Infinity refused
    try:
        system = DerivedSystem.from_json_dict(data)
    except ModelError as err:
        raise ModelError(f"{ref}: {err}") from None
    return ModelSpec(system.name, f"equations read from {ref}", lambda: system, source=ref,
                     key=hashlib.sha256(raw).hexdigest())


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
    path_text, _, func = ref.rpartition(":")
    path = Path(path_text)
    if not func.isidentifier():
        raise ModelError(f"`--model {ref}`: after ':' give the builder function's name, e.g. "
                         f"{path_text}:build")
    if not path.is_file():
        raise ModelError(f"`--model {ref}`: no such file {path}")
    folder = str(path.resolve().parent)
    # run afresh every time, with the modules it imports from its own folder (as a script
    # would find them), imported afresh too: nothing it builds can come from an old import
    for name, m in list(sys.modules.items()):
        f = getattr(m, "__file__", None)
        if f and str(Path(f).resolve().parent) == folder and not name.startswith("bondleg_user_"):
            sys.modules.pop(name, None)
    mod_name = "bondleg_user_" + hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:12]
    spec = importlib.util.spec_from_file_location(mod_name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.path.insert(0, folder)
    # registered while it runs, as an import would: a dataclass defined there needs it
    sys.modules[mod_name] = mod
    try:
        try:
            spec.loader.exec_module(mod)
        except Exception as err:
            raise ModelError(f"`--model {ref}`: importing {path} failed: {type(err).__name__}: "
                             f"{err}") from err
        fn = getattr(mod, func, None)
        if not callable(fn):
            have = [n for n in dir(mod) if callable(getattr(mod, n)) and not n.startswith("_")]
            raise ModelError(f"`--model {ref}`: {path} has no function {func!r}; it has "
                             f"{', '.join(have) or 'none'}")
        try:
            made = fn()
        except Exception as err:
            raise ModelError(f"`--model {ref}`: {func}() raised {type(err).__name__}: "
                             f"{err}") from err
    finally:
        try:
            sys.path.remove(folder)
        except ValueError:
            pass
    from bondgraph import BondGraph

    # run on every load: what it built now is what runs (rebuilt=True: no look-up by source;
    # the key is a digest of what was built, or empty: derived again)
    if isinstance(made, ModelSpec):
        return replace(made, source=ref, key="", rebuilt=True)
    if isinstance(made, BondGraph):
        return replace(spec_from_graph(made, made.name, ref), rebuilt=True)
    from bondgraph import DerivedSystem
    from mechanisms.mechanism import Mechanism

    if isinstance(made, Mechanism):
        if made.source is None:
            made.source = ref
        return replace(spec_from_mechanism(made, key=made.content_digest()), rebuilt=True)
    if isinstance(made, DerivedSystem):
        digest = hashlib.sha256(repr((made.content_hash(), sorted(
            (k, repr(v)) for k, v in made.param_defaults.items()))).encode()).hexdigest()
        return ModelSpec(made.name, f"equations from {ref}", lambda: made, source=ref,
                         key=digest, rebuilt=True)
    raise ModelError(f"`--model {ref}`: {func}() returned {type(made).__name__}; return a "
                     "ModelSpec, a Mechanism, a BondGraph or a DerivedSystem")


def resolve_spec(ref: str) -> ModelSpec:
    """The ModelSpec for what ``--model`` takes (see the module docstring)."""
    if not isinstance(ref, str) or not ref:
        raise ModelError(f"`--model`: expected a model name or file, got {ref!r}")
    if ref in BUILTINS:
        return BUILTINS[ref]()
    examples = list_examples()
    if ref in examples:
        return _from_toml(str(examples[ref]))
    if ".py:" in ref:
        return _from_python(ref)
    if ref.endswith(".toml"):
        return _from_toml(ref)
    if ref.endswith(".json"):
        return _from_json(ref)
    if ref.endswith(".py"):
        raise ModelError(f"`{ref}` is a Python file: name the function in it that builds the "
                         f"model, as `{ref}:FUNCTION` (for example `{ref}:build`)")
    known = list(BUILTINS) + list(examples)
    close = difflib.get_close_matches(ref, known, n=2)
    hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
    raise ModelError(
        f"no built-in model {ref!r}{hint}; `bondleg models` lists them ({', '.join(known)}); "
        "or give a model file (.toml), an equations file (.json) or a Python builder "
        "path/to/module.py:function")


def get_graph(name: str):
    """The bond graph of a model."""
    return resolve_spec(name).build()
