"""Named, editable parameter sets of the Linkage Leg (Ragusila & Emami 2014).

The numbers live in JSON files under ``leg_models/params/`` (``case1.json``, ``case2.json``,
``case3.json``); their format is described in ``leg_models/params/README.md``.  This module reads
one file, checks it, converts it to SI units with angles in radians, and returns a frozen
:class:`LegParameters`.

Geometry (all points in the plane, ``u(a) = (cos a, sin a)``)::

    O1 = O0 + a1 u(th1)                  knee
    O2 = O1 + a4 u(th1 + th2)            ankle
    O3 = O2 + a5 u(th1)                  toe
    O4 = O0 + a3 u(th1)                  tendon end on the thigh
    O5 = O4 + a8 u(th1 + th2)            tendon end on the foot
       = O2 - a6 u(th1)                  (the same point: the four-bar is a parallelogram)

    toe - O0 = (a1 + a5) u(th1) + a4 u(th1 + th2)

Centres of mass are at mid-link, except the foot's, which lies ``x3`` from O3 along O3O5.

Only the standard library and numpy are used; errors are :class:`bondgraph.errors.ModelError`.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from bondgraph.errors import ModelError

__all__ = [
    "LegParameters",
    "load_case",
    "parse_parameters",
    "case_path",
    "PARAMS_DIR",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "TOUCHDOWN_TOLERANCE_M",
    "PARALLELOGRAM_TOLERANCE_M",
]

PARAMS_DIR = Path(__file__).resolve().parent / "params"
FORMAT_NAME = "bondleg.leg_parameters"
FORMAT_VERSION = 1

#: The toe offset asked for at touchdown must be reachable with the given knee angle to this
#: accuracy (the shipped files ask for 0.99726 m where th2 = -102 deg gives 0.99745 m).
TOUCHDOWN_TOLERANCE_M = 1e-3
#: a2 == a6, a4 == a8, a3 + a2 == a1, a5 + a6 == a7 must hold to this accuracy.
PARALLELOGRAM_TOLERANCE_M = 1e-9

_DEG = math.pi / 180.0

#: The JSON Schema of a parameter file (field names, types, units, ranges); the cross-field
#: rules (parallelogram, reachable touchdown, gain pairs) are checked here in Python.
SCHEMA_PATH = PARAMS_DIR / "leg_parameters.schema.json"


@dataclass(frozen=True)
class LegParameters:
    """One parameter set of the Linkage Leg, in SI units, angles in radians.

    Generalised coordinates used by the initial states: ``q = (x, y, th1, th2)``, the hip (robot
    body) position and the hip and knee angles.

    Attributes
    ----------
    a1 ... a8 : float
        Link lengths (m), see the module docstring.
    x3 : float
        Distance of the foot's centre of mass from the toe O3 along O3O5 (m).
    m1, m2, m3, m4 : float
        Masses of thigh, tibia, foot, tendon (kg).  ``mrobot``: the robot body, a point at O0.
    I1, I2, I3, I4 : float
        Moments of inertia about each link's centre of mass (kg m^2).
    l1, l2, l3, l4 : float or None
        The bar lengths the inertias were computed from (``I = m l^2 / 12``), if the file says.
    g : float
        Gravity (m/s^2), acting along -y.
    k_knee : float
        Stance knee spring (N m/rad), torque ``-k_knee (th2 - stance_th2)`` between thigh and tibia.
    k_ground, c_ground : float
        Stance toe-ground spring (N/m) and damper (N s/m), in x and in y.
    stance_th1 : float
        Touchdown hip angle (rad), DERIVED: solved so that the toe points along
        ``stance_toe_from_hip`` (least squares; the residual is ``stance_touchdown_residual``).
    stance_body_position : (float, float)
        DERIVED: ``stance_toe_touchdown - (toe - O0)`` at the touchdown angles.
    hip_kp, hip_kd, hip_th_td : float
        Swing hip law ``tau = J_hip (hip_kp (hip_th_td - th1) - hip_kd dth1/dt)``.
    """

    name: str
    path: str
    # geometry
    a1: float
    a2: float
    a3: float
    a4: float
    a5: float
    a6: float
    a7: float
    a8: float
    x3: float
    # masses and inertias
    m1: float
    m2: float
    m3: float
    m4: float
    mrobot: float
    I1: float
    I2: float
    I3: float
    I4: float
    l1: float | None
    l2: float | None
    l3: float | None
    l4: float | None
    g: float
    # stance
    k_knee: float
    k_ground: float
    c_ground: float
    stance_t_max: float
    stance_th1: float
    stance_th2: float
    stance_dth1: float
    stance_dth2: float
    stance_body_velocity: tuple[float, float]
    stance_toe_from_hip: tuple[float, float]
    stance_toe_touchdown: tuple[float, float]
    stance_body_position: tuple[float, float]
    stance_touchdown_residual: float
    # swing
    swing_duration: float
    swing_th1: float
    swing_th2: float
    swing_dth1: float
    swing_dth2: float
    swing_body_position: tuple[float, float]
    swing_body_velocity: tuple[float, float]
    hip_kp: float
    hip_kd: float
    hip_th_td: float
    hip_omega_n: float
    hip_zeta: float
    provenance: Mapping[str, Mapping[str, tuple[str, ...]]] = field(
        default_factory=dict, repr=False, compare=False
    )

    # -- derived quantities -------------------------------------------------------------------
    @property
    def masses(self) -> dict[str, float]:
        """``{'m1': ..., 'm2': ..., 'm3': ..., 'm4': ..., 'mrobot': ...}``."""
        return {k: getattr(self, k) for k in ("m1", "m2", "m3", "m4", "mrobot")}

    @property
    def inertias(self) -> dict[str, float]:
        """``{'I1': ..., 'I4': ...}`` about each centre of mass."""
        return {k: getattr(self, k) for k in ("I1", "I2", "I3", "I4")}

    @property
    def knee_rest(self) -> float:
        """Knee-spring rest angle (rad): the touchdown knee angle."""
        return self.stance_th2

    @property
    def stance_q0(self) -> tuple[float, float, float, float]:
        """Touchdown ``(x, y, th1, th2)``."""
        x, y = self.stance_body_position
        return (x, y, self.stance_th1, self.stance_th2)

    @property
    def stance_qd0(self) -> tuple[float, float, float, float]:
        vx, vy = self.stance_body_velocity
        return (vx, vy, self.stance_dth1, self.stance_dth2)

    @property
    def swing_q0(self) -> tuple[float, float, float, float]:
        x, y = self.swing_body_position
        return (x, y, self.swing_th1, self.swing_th2)

    @property
    def swing_qd0(self) -> tuple[float, float, float, float]:
        vx, vy = self.swing_body_velocity
        return (vx, vy, self.swing_dth1, self.swing_dth2)

    def toe_from_hip(self, th1: float, th2: float) -> np.ndarray:
        """``toe - O0 = (a1 + a5) u(th1) + a4 u(th1 + th2)``, shape (2,)."""
        return (self.a1 + self.a5) * _u(th1) + self.a4 * _u(th1 + th2)

    def centres_from_hip(self, th1: float, th2: float) -> np.ndarray:
        """Centres of mass of thigh, tibia, foot, tendon relative to O0, shape (4, 2)."""
        u1, u12 = _u(th1), _u(th1 + th2)
        thigh = 0.5 * self.a1 * u1
        tibia = self.a1 * u1 + 0.5 * self.a4 * u12
        foot = (self.a1 + self.a5 - self.x3) * u1 + self.a4 * u12  # O3 - x3 u(th1)
        tendon = self.a3 * u1 + 0.5 * self.a8 * u12
        return np.array([thigh, tibia, foot, tendon])

    def hip_inertia(self, th1: float, th2: float) -> float:
        """Moment of inertia of the four links about O0 (kg m^2) in the configuration (th1, th2).

        ``J = sum_k I_k + m_k |G_k - O0|^2`` (parallel axis), k = thigh, tibia, foot, tendon.
        """
        r = self.centres_from_hip(th1, th2)
        m = np.array([self.m1, self.m2, self.m3, self.m4])
        inertia = np.array([self.I1, self.I2, self.I3, self.I4])
        return float(np.sum(inertia + m * np.sum(r * r, axis=1)))

    @property
    def swing_j_hip(self) -> float:
        """``J_hip`` of the swing hip law: :meth:`hip_inertia` at the swing initial state."""
        return self.hip_inertia(self.swing_th1, self.swing_th2)

    def is_reconstructed(self, section: str, field_name: str) -> bool | None:
        """True if the file marks ``section.field_name`` RECONSTRUCTED, False if given, else None."""
        prov = self.provenance.get(section, {})
        if field_name in prov.get("RECONSTRUCTED", ()):
            return True
        if field_name in prov.get("given", ()):
            return False
        return None


def _u(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


# ----------------------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------------------
def case_path(n: int | str) -> Path:
    """Path of a shipped parameter file: ``case_path(3)`` or ``case_path('case3')``."""
    name = f"case{n}" if isinstance(n, int) else str(n)
    if not name.endswith(".json"):
        name += ".json"
    return PARAMS_DIR / name


def load_case(n_or_path: int | str | Path, *, strict: bool = False) -> LegParameters:
    """Load and check one Linkage Leg parameter file.

    Parameters
    ----------
    n_or_path : int, str or Path
        ``1``, ``2``, ``3`` (or ``'case3'``) for a shipped file in ``leg_models/params/``, or the
        path of a JSON file in the same format (see ``leg_models/params/README.md``).
    strict : bool
        If True an unknown field is an error; by default it is a warning (``UserWarning``).

    Returns
    -------
    LegParameters
        SI units, angles in radians, with the touchdown hip angle solved.

    Raises
    ------
    ModelError
        The file is missing or not JSON, or some fields are missing, of the wrong type, out of
        range or inconsistent.  All problems are listed, one per line, each naming the field.

    Examples
    --------
    >>> p = load_case(3)
    >>> round(math.degrees(p.stance_th1), 1)
    -45.1
    """
    if isinstance(n_or_path, bool):
        raise ModelError(f"`n_or_path`: expected a case number 1..3 or a file path, found {n_or_path!r}")
    if isinstance(n_or_path, int) or (
        isinstance(n_or_path, str) and not n_or_path.endswith(".json") and "/" not in n_or_path
    ):
        path = case_path(n_or_path)
        if not path.is_file():
            shipped = sorted(p.stem for p in PARAMS_DIR.glob("*.json"))
            raise ModelError(
                f"parameter set {n_or_path!r}: no file {path}; shipped sets are {shipped}, "
                f"or pass the path of a JSON file"
            )
    else:
        path = Path(n_or_path)
    from bondgraph.files import loads_json, read_input

    # a regular file of at most MAX_FILE_BYTES (not /dev/zero, a FIFO or a huge file)
    raw = read_input(path, "parameter file", binary=True, limit=MAX_FILE_BYTES)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ModelError(f"parameter file {path}: not UTF-8 text (byte {err.start}); save it as "
                         "UTF-8") from None
    # strict JSON: a key twice, NaN and Infinity are refused
    data = loads_json(text, f"parameter file {path}", parse_int=_parse_int)
    return parse_parameters(data, source=str(path), strict=strict)


#: The largest parameter file read (bytes).
MAX_FILE_BYTES = 1_000_000


def _parse_int(text: str):
    if len(text.lstrip("-")) > 15:
        raise ValueError(f"the integer {text[:20]}... has {len(text)} digits; write numbers as "
                         "decimals within the float range")
    return int(text)


def parse_parameters(data: Mapping[str, Any], source: str = "<dict>", *,
                     strict: bool = False) -> LegParameters:
    """Check and convert an already-parsed parameter file (see :func:`load_case`).

    ``source`` is the name used in error messages (normally the file path).
    """
    if not isinstance(data, Mapping):
        raise ModelError(f"parameter file {source}: top level must be a JSON object, "
                         f"found {type(data).__name__}")
    problems, unknown = _schema_problems(data)

    if unknown:
        shown = unknown[:10]
        lines = [f"`{u[:80]}`: unknown field (a typo? see leg_models/params/README.md)"
                 for u in shown]
        if len(unknown) > len(shown):
            lines.append(f"and {len(unknown) - len(shown)} more unknown fields")
        if strict:
            problems.extend(lines)
        else:
            warnings.warn(f"parameter file {source}: ignoring " + "; ".join(lines),
                          UserWarning, stacklevel=3)
    # Cross-field checks, each run when the fields it reads passed the checks above, so that
    # every problem is reported in one go.
    def sound(*prefixes: str) -> bool:
        return not any(pr.startswith(f"`{x}") for pr in problems for x in prefixes)

    geo_ok = sound("geometry")
    if geo_ok:
        geo = data["geometry"]
        a = {i: float(geo[f"a{i}_m"]) for i in range(1, 9)}
        _check_parallelogram(a, float(geo["x3_m"]), problems)
    gains = _hip_gains(data["swing"]["hip_torque_law"], problems) if sound("swing`", "swing.hip_torque_law") else None
    touchdown = None
    if geo_ok and sound("stance`", "stance.initial_state"):
        touchdown = _touchdown(a, data["stance"]["initial_state"], problems)
    if problems:
        _raise(source, problems)
    if gains is None or touchdown is None:  # cannot happen: each returns None only with a problem
        raise RuntimeError(f"parameter file {source}: internal check failed")
    kp, kd, wn, zeta = gains
    th2_td, target, leg, residual = touchdown
    geo, mas, ine = data["geometry"], data["masses"], data["inertias"]
    st, sw = data["stance"], data["swing"]
    ist = st["initial_state"]
    x3 = float(geo["x3_m"])

    th1_td = math.atan2(target[1], target[0]) - math.atan2(leg.imag, leg.real)
    th1_td = math.atan2(math.sin(th1_td), math.cos(th1_td))
    toe_rel = (a[1] + a[5]) * _u(th1_td) + a[4] * _u(th1_td + th2_td)
    toe_td = tuple(float(v) for v in ist["toe_touchdown_m"])
    body0 = (toe_td[0] - float(toe_rel[0]), toe_td[1] - float(toe_rel[1]))

    isw = sw["initial_state"]
    name = data.get("name") or Path(source).stem
    prov = {}
    for sec in ("geometry", "masses", "inertias", "environment", "stance", "swing"):
        pv = data[sec].get("provenance", {})
        prov[sec] = {k: tuple(v) for k, v in pv.items()}

    def vec(v):
        return (float(v[0]), float(v[1]))

    return LegParameters(
        name=str(name),
        path=str(source),
        a1=a[1], a2=a[2], a3=a[3], a4=a[4], a5=a[5], a6=a[6], a7=a[7], a8=a[8], x3=x3,
        m1=float(mas["m1_kg"]), m2=float(mas["m2_kg"]), m3=float(mas["m3_kg"]), m4=float(mas["m4_kg"]),
        mrobot=float(mas["mrobot_kg"]),
        I1=float(ine["I1_kg_m2"]), I2=float(ine["I2_kg_m2"]), I3=float(ine["I3_kg_m2"]),
        I4=float(ine["I4_kg_m2"]),
        l1=_opt(ine.get("l1_m")), l2=_opt(ine.get("l2_m")), l3=_opt(ine.get("l3_m")), l4=_opt(ine.get("l4_m")),
        g=float(data["environment"]["g_m_s2"]),
        k_knee=float(st["knee_spring_N_m_per_deg"]) / _DEG,
        k_ground=float(st["ground_k_N_per_m"]),
        c_ground=float(st["ground_c_N_s_per_m"]),
        stance_t_max=float(st["t_max_s"]),
        stance_th1=th1_td,
        stance_th2=th2_td,
        stance_dth1=float(ist["dth1_deg_s"]) * _DEG,
        stance_dth2=float(ist["dth2_deg_s"]) * _DEG,
        stance_body_velocity=vec(ist["body_velocity_m_s"]),
        stance_toe_from_hip=vec(target),
        stance_toe_touchdown=vec(toe_td),
        stance_body_position=body0,
        stance_touchdown_residual=residual,
        swing_duration=float(sw["duration_s"]),
        swing_th1=float(isw["th1_deg"]) * _DEG,
        swing_th2=float(isw["th2_deg"]) * _DEG,
        swing_dth1=float(isw["dth1_deg_s"]) * _DEG,
        swing_dth2=float(isw["dth2_deg_s"]) * _DEG,
        swing_body_position=vec(isw["body_position_m"]),
        swing_body_velocity=vec(isw["body_velocity_m_s"]),
        hip_kp=float(kp), hip_kd=float(kd), hip_th_td=float(sw["hip_torque_law"]["th_td_deg"]) * _DEG,
        hip_omega_n=float(wn), hip_zeta=float(zeta),
        provenance=prov,
    )


def _check_parallelogram(a: dict[int, float], x3: float, problems: list[str]) -> None:
    tol = PARALLELOGRAM_TOLERANCE_M
    for lhs, rhs, text in (
        (a[2], a[6], "`geometry.a2_m` (O1O4) must equal `geometry.a6_m` (O2O5)"),
        (a[4], a[8], "`geometry.a4_m` (O1O2, tibia) must equal `geometry.a8_m` (O4O5, tendon)"),
        (a[3] + a[2], a[1], "`geometry.a3_m` + `geometry.a2_m` (O0O4 + O4O1) must equal `geometry.a1_m` (O0O1)"),
        (a[5] + a[6], a[7], "`geometry.a5_m` + `geometry.a6_m` (O2O3 + O2O5) must equal `geometry.a7_m` (O3O5)"),
    ):
        if abs(lhs - rhs) > tol:
            problems.append(f"{text} for the four-bar to be a parallelogram; found {lhs:.12g} vs {rhs:.12g}")
    if x3 > a[7]:
        problems.append(f"`geometry.x3_m`: the foot's centre lies on O3O5, so expected 0 <= x3 <= a7 = {a[7]:g} m, "
                        f"found {x3:g}")


def _hip_gains(law: Mapping[str, Any], problems: list[str]) -> tuple[float, float, float, float] | None:
    """``(kp, kd, omega_n, zeta)`` from either pair; None (and a problem) if inconsistent."""
    kp, kd, wn, zeta = (law.get(k) for k in ("kp_per_s2", "kd_per_s", "omega_n_rad_s", "zeta"))
    for a, b, an, bn in ((kp, kd, "kp_per_s2", "kd_per_s"), (wn, zeta, "omega_n_rad_s", "zeta")):
        if (a is None) != (b is None):
            given, missing = (an, bn) if b is None else (bn, an)
            problems.append(f"`swing.hip_torque_law.{given}` is given without `{missing}`; give "
                            "both of the pair (or neither)")
            return None
    have_gains = kp is not None and kd is not None
    have_modal = wn is not None and zeta is not None
    if not have_gains and not have_modal:
        problems.append("`swing.hip_torque_law`: give `kp_per_s2` and `kd_per_s`, or `omega_n_rad_s` and `zeta` "
                        "(kp = omega_n^2, kd = 2 zeta omega_n)")
        return None
    if have_gains and have_modal:
        if not (math.isclose(kp, wn * wn, rel_tol=1e-9)
                and math.isclose(kd, 2 * zeta * wn, rel_tol=1e-9, abs_tol=1e-12)):
            problems.append(
                f"`swing.hip_torque_law`: `kp_per_s2` = {kp:g} and `kd_per_s` = {kd:g} disagree with "
                f"`omega_n_rad_s` = {wn:g}, `zeta` = {zeta:g} (expected kp = {wn * wn:g}, kd = {2 * zeta * wn:g}); "
                f"edit both pairs or delete one"
            )
            return None
    elif have_modal:
        kp, kd = wn * wn, 2 * zeta * wn
    else:
        wn = math.sqrt(kp)
        zeta = kd / (2 * wn) if wn > 0 else float("nan")
    return float(kp), float(kd), float(wn), float(zeta)


def _touchdown(a: dict[int, float], ist: Mapping[str, Any], problems: list[str]):
    """Check that the requested toe offset is reachable with the touchdown knee angle.

    Returns ``(th2_td, target, leg, residual)`` with ``leg`` the complex toe offset at th1 = 0.
    """
    th2_td = float(ist["th2_deg"]) * _DEG
    target = np.array(ist["toe_from_hip_m"], dtype=float)
    leg = (a[1] + a[5]) + a[4] * complex(math.cos(th2_td), math.sin(th2_td))
    reach, want = abs(leg), float(np.hypot(*target))
    residual = abs(reach - want)
    if want == 0.0:
        problems.append("`stance.initial_state.toe_from_hip_m`: the toe offset must not be zero")
        return None
    if residual > TOUCHDOWN_TOLERANCE_M:
        problems.append(
            f"`stance.initial_state.toe_from_hip_m`: the toe cannot reach {[float(v) for v in target]} with "
            f"`stance.initial_state.th2_deg` = {ist['th2_deg']:g}: hip-to-toe distance is {reach:.5f} m, "
            f"asked {want:.5f} m (tolerance {TOUCHDOWN_TOLERANCE_M:g} m); change the offset or the knee angle"
        )
        return None
    return th2_td, target, leg, residual


def _opt(v: Any) -> float | None:
    return None if v is None else float(v)


def _raise(source: str, problems: list[str]) -> None:
    n = len(problems)
    head = f"parameter file {source}: {n} problem{'s' if n != 1 else ''}:"
    raise ModelError("\n".join([head] + [f"  - {p}" for p in problems]))


def _schema():
    if "schema" not in _SCHEMA_CACHE:
        _SCHEMA_CACHE["schema"] = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    return _SCHEMA_CACHE["schema"]


_SCHEMA_CACHE: dict = {}


def _schema_problems(data: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    """The schema's verdict as messages naming the field, what it expects, and what was found.

    Returns ``(problems, unknown_fields)``.
    """
    import jsonschema

    problems, unknown, reported = [], [], []
    validator = jsonschema.Draft202012Validator(_schema())
    for err in sorted(validator.iter_errors(data), key=lambda e: [str(p) for p in e.absolute_path]):
        where = ".".join(str(p) for p in err.absolute_path)
        sub = err.schema
        if err.validator == "additionalProperties" and err.validator_value is False:
            extra = sorted(set(err.instance) - set(sub.get("properties", {})))
            unknown.extend(f"{where + '.' if where else ''}{k}" for k in extra)
        elif err.validator == "required":
            for name in sub["required"]:
                if isinstance(err.instance, Mapping) and name not in err.instance:
                    spec = sub["properties"][name]
                    problems.append(f"`{where + '.' if where else ''}{name}`: missing; expected "
                                    f"{_describe(spec)}")
        elif err.validator == "const":
            if where == "format_version":
                problems.append(f"`format_version`: this loader reads version {FORMAT_VERSION}, "
                                f"found {_show(err.instance)}")
            else:
                problems.append(f"`{where}`: expected {err.validator_value!r}, found "
                                f"{_show(err.instance)}")
        elif err.validator in ("minimum", "exclusiveMinimum"):
            u = f" {sub['unit']}" if sub.get("unit") else ""
            if err.validator == "minimum":
                problems.append(f"`{where}`: must not be negative (expected >= 0{u}), found "
                                f"{err.instance!r}")
            else:
                problems.append(f"`{where}`: must be positive (expected > 0{u}), found "
                                f"{err.instance!r}")
        else:  # type, items, array length, provenance names: the field's expected form
            field_path = list(err.absolute_path)
            if any(field_path[:len(q)] == q for q in reported):
                continue  # inside a field already reported
            reported.append([p for p in field_path if not isinstance(p, int)])
            node_schema = _schema_at(field_path)
            value = _value_at(data, field_path)
            problems.append(f"`{_field_of(field_path)}`: expected {_describe(node_schema)}, "
                            f"found {_show(value)}")
    for path, value in _numbers(data):
        if not math.isfinite(value):
            problems.append(f"`{'.'.join(path)}`: expected a finite number, found {value!r}")
    return list(dict.fromkeys(problems)), unknown


def _schema_at(path):
    """The schema of the field at `path` (array indices lead to the array's own schema)."""
    node = _schema()
    for p in path:
        if isinstance(p, int):
            return node
        node = node.get("properties", {}).get(p, {})
        if "$ref" in node:
            node = _schema()["$defs"][node["$ref"].rsplit("/", 1)[1]]
    return node


def _value_at(data, path):
    for p in path:
        if isinstance(p, int):
            return data
        data = data[p]
    return data


def _field_of(path) -> str:
    return ".".join(str(p) for p in path if not isinstance(p, int))


def _numbers(d, prefix=()):
    if isinstance(d, Mapping):
        for k, v in d.items():
            yield from _numbers(v, prefix + (str(k),))
    elif isinstance(d, list):
        for v in d:
            yield from _numbers(v, prefix)
    elif isinstance(d, float):
        yield prefix, d


def _describe(spec: Mapping[str, Any]) -> str:
    u = f" in {spec['unit']}" if spec.get("unit") else ""
    t = spec.get("type")
    types = t if isinstance(t, list) else [t]
    if "number" in types:
        rng = " >= 0" if "minimum" in spec else (" > 0" if "exclusiveMinimum" in spec else "")
        return f"a number{rng}{u}"
    if "array" in types:
        return f"a list of two numbers [x, y]{u}"
    if "integer" in types:
        return "an integer"
    if "string" in types:
        return "a string"
    if "propertyNames" in spec:
        return '{"given": [field names], "RECONSTRUCTED": [field names]}'
    return "a section (JSON object)" if "properties" in spec else "an object"


def _show(value: Any) -> str:
    try:
        text = json.dumps(value) if not isinstance(value, float) else repr(value)
    except (TypeError, ValueError):
        text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(value).__name__} {text}"
