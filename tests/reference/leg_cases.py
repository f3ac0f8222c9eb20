"""The parameter files of the Linkage Leg, read independently of the project.

Part of the independent reference (``leg_mechanics.py``): it imports only the standard library,
numpy and scipy.  Every numeric field name ends in its unit (``_deg`` degrees, ``_deg_s`` degrees
per second, ``_N_m_per_deg`` newton metres per degree, SI otherwise); :data:`UNIT_SUFFIXES` holds
the factors to SI with angles in radians.  The touchdown hip angle ``th1`` minimises
``|toe(th1, th2_td) - O0 - toe_from_hip|^2`` (``scipy.optimize.least_squares``); the hip starts at
``toe_touchdown - (toe - O0)``, the ground is the line ``y = toe_touchdown[1]``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from scipy.optimize import least_squares

__all__ = ["CASE_DIR", "UNIT_SUFFIXES", "Case", "read_case"]

#: The parameter files live beside the package; they are read as data, never imported.
CASE_DIR = Path(__file__).resolve().parents[2] / "leg_models" / "params"

#: Field-name suffix -> factor to SI units with angles in radians (longest suffix wins).
UNIT_SUFFIXES: dict[str, float] = {
    "_m": 1.0, "_kg": 1.0, "_kg_m2": 1.0, "_s": 1.0, "_m_s": 1.0, "_m_s2": 1.0,
    "_N_per_m": 1.0, "_N_s_per_m": 1.0, "_per_s": 1.0, "_per_s2": 1.0, "_rad_s": 1.0,
    "_deg": math.pi / 180.0, "_deg_s": math.pi / 180.0, "_N_m_per_deg": 180.0 / math.pi,
}


# ----------------------------------------------------------------------------------------------
# Parameter files
# ----------------------------------------------------------------------------------------------
def _si(section: Mapping[str, Any], key: str) -> float | tuple[float, float]:
    """``section[key]`` in SI units (angles in rad), the factor taken from the key's suffix."""
    suffix = max((s for s in UNIT_SUFFIXES if key.endswith(s)), key=len, default=None)
    factor = 1.0 if suffix is None else UNIT_SUFFIXES[suffix]
    v = section[key]
    if isinstance(v, list):
        return (float(v[0]) * factor, float(v[1]) * factor)
    return float(v) * factor


def _toe_rel(a1: float, a4: float, a5: float, th1: float, th2: float) -> np.ndarray:
    """``toe - O0 = (a1 + a5) u(th1) + a4 u(th1 + th2)``."""
    return np.array([(a1 + a5) * math.cos(th1) + a4 * math.cos(th1 + th2),
                     (a1 + a5) * math.sin(th1) + a4 * math.sin(th1 + th2)])


def _solve_touchdown(a1: float, a4: float, a5: float, th2: float,
                     target: tuple[float, float]) -> tuple[float, float]:
    """Least-squares touchdown hip angle: ``min |toe(th1, th2) - O0 - target|^2``; and the residual.

    ``scipy.optimize.least_squares`` stops where the cost no longer changes in floating point
    (``th1`` then carries an error ~ sqrt(eps) |r|, about 1e-12 rad, the residual being 1.8e-4 m);
    two Gauss-Newton steps on the normal equation ``J^T r = 0`` finish the solve to rounding.
    """
    tgt = np.asarray(target, dtype=float)

    def resid(v):
        return _toe_rel(a1, a4, a5, float(v[0]), th2) - tgt

    def jac(v):
        th1 = float(v[0])
        return np.array([[-(a1 + a5) * math.sin(th1) - a4 * math.sin(th1 + th2)],
                         [(a1 + a5) * math.cos(th1) + a4 * math.cos(th1 + th2)]])

    sol = least_squares(resid, x0=[math.atan2(tgt[1], tgt[0])], jac=jac, method="lm",
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    x = np.array(sol.x, dtype=float)
    for _ in range(2):
        J = jac(x)
        x = x - np.linalg.solve(J.T @ J, J.T @ resid(x))
    th1 = math.atan2(math.sin(float(x[0])), math.cos(float(x[0])))
    return th1, float(np.linalg.norm(resid([th1])))


@dataclass(frozen=True)
class Case:
    """One parameter file, read and converted by this module (SI units, angles in rad).

    ``values`` holds the physical constants by their :data:`PARAM_NAMES` names (geometry,
    masses, inertias, ``g``, ``k_knee`` in N m/rad, ``k_ground``, ``c_ground``).
    """

    name: str
    values: Mapping[str, float] = field(repr=False)
    stance_t_max: float
    stance_th1: float            # solved by least squares
    stance_th2: float
    stance_rates: tuple[float, float]
    stance_velocity: tuple[float, float]
    toe_target: tuple[float, float]
    toe_anchor: tuple[float, float]
    touchdown_residual: float
    swing_duration: float
    swing_th1: float
    swing_th2: float
    swing_rates: tuple[float, float]
    swing_velocity: tuple[float, float]
    swing_position: tuple[float, float]
    kp: float
    kd: float
    th_td: float

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    @property
    def ground_y(self) -> float:
        """Height of the ground line (the touchdown toe height)."""
        return self.toe_anchor[1]

    def toe_rel(self, th1: float, th2: float) -> np.ndarray:
        """``toe - O0`` at the angles ``(th1, th2)``."""
        v = self.values
        return _toe_rel(v["a1"], v["a4"], v["a5"], th1, th2)

    def stance_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Touchdown ``(q0, qd0)``: toe at the anchor, knee at rest."""
        hip = np.asarray(self.toe_anchor) - self.toe_rel(self.stance_th1, self.stance_th2)
        q0 = np.array([hip[0], hip[1], self.stance_th1, self.stance_th2])
        qd0 = np.array([*self.stance_velocity, *self.stance_rates])
        return q0, qd0

    def swing_state(self, start: str = "liftoff") -> tuple[np.ndarray, np.ndarray]:
        """Swing ``(q0, qd0)``.

        ``start="liftoff"``: the hip at ``x = 0`` and at the height that puts the toe on the
        ground line (as just after lift-off, the start of a full step); ``"file"``: the hip at
        the file's ``body_position_m``.
        """
        if start == "liftoff":
            hip = (0.0, self.ground_y - float(self.toe_rel(self.swing_th1, self.swing_th2)[1]))
        elif start == "file":
            hip = self.swing_position
        else:
            raise ValueError(f"`start`: expected 'liftoff' or 'file', found {start!r}")
        q0 = np.array([hip[0], hip[1], self.swing_th1, self.swing_th2])
        qd0 = np.array([*self.swing_velocity, *self.swing_rates])
        return q0, qd0


def read_case(case: int | str | Path | Mapping[str, Any] | Case) -> Case:
    """Read a parameter file: ``1``, ``2``, ``3`` (the shipped ``case<n>.json``), a path or a dict."""
    if isinstance(case, Case):
        return case
    if isinstance(case, Mapping):
        data, name = case, str(case.get("name", "<dict>"))
    else:
        path = CASE_DIR / f"case{case}.json" if isinstance(case, int) else Path(case)
        data = json.loads(path.read_text(encoding="utf-8"))
        name = str(data.get("name", path.stem))
    geo, mas, ine = data["geometry"], data["masses"], data["inertias"]
    st, sw = data["stance"], data["swing"]
    ist, isw, law = st["initial_state"], sw["initial_state"], sw["hip_torque_law"]
    values = {f"a{i}": _si(geo, f"a{i}_m") for i in range(1, 9)}
    values["x3"] = _si(geo, "x3_m")
    values.update({k: _si(mas, f"{k}_kg") for k in ("m1", "m2", "m3", "m4", "mrobot")})
    values.update({f"I{i}": _si(ine, f"I{i}_kg_m2") for i in range(1, 5)})
    values["g"] = _si(data["environment"], "g_m_s2")
    values["k_knee"] = _si(st, "knee_spring_N_m_per_deg")
    values["k_ground"] = _si(st, "ground_k_N_per_m")
    values["c_ground"] = _si(st, "ground_c_N_s_per_m")
    if "kp_per_s2" in law and "kd_per_s" in law:
        kp, kd = _si(law, "kp_per_s2"), _si(law, "kd_per_s")
    else:
        wn, zeta = _si(law, "omega_n_rad_s"), float(law["zeta"])
        kp, kd = wn * wn, 2.0 * zeta * wn
    th2_td = _si(ist, "th2_deg")
    target = _si(ist, "toe_from_hip_m")
    th1_td, residual = _solve_touchdown(values["a1"], values["a4"], values["a5"], th2_td, target)
    return Case(
        name=name, values=values, stance_t_max=_si(st, "t_max_s"),
        stance_th1=th1_td, stance_th2=th2_td,
        stance_rates=(_si(ist, "dth1_deg_s"), _si(ist, "dth2_deg_s")),
        stance_velocity=_si(ist, "body_velocity_m_s"), toe_target=target,
        toe_anchor=_si(ist, "toe_touchdown_m"), touchdown_residual=residual,
        swing_duration=_si(sw, "duration_s"), swing_th1=_si(isw, "th1_deg"),
        swing_th2=_si(isw, "th2_deg"), swing_rates=(_si(isw, "dth1_deg_s"), _si(isw, "dth2_deg_s")),
        swing_velocity=_si(isw, "body_velocity_m_s"), swing_position=_si(isw, "body_position_m"),
        kp=float(kp), kd=float(kd), th_td=_si(law, "th_td_deg"),
    )
