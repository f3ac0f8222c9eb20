"""Does the Linkage Leg (case 3) hop periodically?  A documented fixed-point search.

The model is ``linkage-leg-hop`` (leg_models/examples/linkage_leg_hop.toml): the case-3 leg with
the toe on a unilateral ground contact, flight (knee free, the reconstruction's hip law placing
the leg at th_td) and stance (knee spring from its touchdown angle, the toe's spring and damper)
repeated. The return map runs from apex to apex (``robot_vy = 0`` falling, in flight) on the
independent coordinates: ``robot_y, robot_vx, thigh_theta, tibia_theta, thigh_omega,
tibia_omega`` (``robot_x`` is cyclic; the knee spring's deflection is reset at touchdown, so it
does not enter; the foot and tendon follow from the parallelogram). Fixed points by
``gaits.find_fixed_point`` (damped Newton on whole strides, central differences).

Run: ``python examples/linkage_leg_hop_search.py`` (a minute or two); it prints each case.
"""

from __future__ import annotations

import sys

import numpy as np

NAMES = ("robot_x", "robot_y", "robot_vx", "robot_vy", "thigh_theta", "tibia_theta",
         "thigh_omega", "tibia_omega")


class HopStride:
    """``(X, P) -> (X_next, period, status)`` on the reduced apex state (`NAMES`)."""

    def __init__(self, model, rtol=1e-10, atol=1e-12):
        from leg_models.examples import load_example

        self.model, self.rtol, self.atol = model, rtol, atol
        self.cm = model.compiled()
        self.hy = model.hybrid("hop")
        self.mech = load_example("linkage-leg-hop")

    def full(self, xr, p):
        cm = self.cm
        x = dict.fromkeys(cm.state_names, 0.0)
        x.update(zip(NAMES, xr))
        x["foot_theta"], x["tendon_theta"] = x["thigh_theta"], x["tibia_theta"]  # first guess
        values = dict(zip(cm.param_names, p))
        x = self.mech.complete_state(x, values, given=("thigh_theta", "tibia_theta"))
        return np.array([x[n] for n in cm.state_names])

    def __call__(self, X, P):
        from codegen.status import Status

        X, P = np.atleast_2d(X), np.atleast_2d(P)
        if P.shape[0] == 1:
            P = np.repeat(P, X.shape[0], axis=0)
        full = np.array([self.full(x, p) for x, p in zip(X, P)])
        s = self.hy.strides(full, P, n=1, section="apex", rtol=self.rtol, atol=self.atol)
        idx = [self.cm.state_names.index(n) for n in NAMES]
        status = np.where(s.status == Status.STRIDES, 0, s.status)
        return s.x[:, idx], s.t, status.astype(np.int64)


def hop_map(model, overrides=None, x_ref=None):
    from gaits import ReturnMap

    cm = model.compiled()
    p = cm.params(**model.values("hop", overrides=overrides or {}))
    if x_ref is None:
        x0 = dict(zip(cm.state_names, model.initial_state("hop")))
        x_ref = [x0[n] for n in NAMES]
    return ReturnMap(HopStride(model), NAMES, x_ref, section={"robot_vy": 0.0},
                     ignore=("robot_x",), param_names=cm.param_names, params=p,
                     stride_tol=1e-10)


def apex_energies(model, overrides=None, n=6):
    """The mechanical energy at the first `n` apexes from the default apex (J)."""
    cm = model.compiled()
    p = cm.params(**model.values("hop", overrides=overrides or {}))
    r = model.simulate("hop", strides=n, overrides=overrides, rtol=1e-10, atol=1e-12)
    k = cm.output_names.index("energy")
    x0 = model.initial_state("hop")
    return ([float(cm.outputs(0.0, x0, p)[k])]
            + [float(cm.outputs(0.0, x, p)[k]) for x in r.x_sections], r.status, r.message)


def main(out=sys.stdout):
    from bondleg.runtime import load_model
    from gaits import find_fixed_point

    model = load_model("linkage-leg-hop")
    cases = [("the reconstruction (ground 1e4 N/m, 100 N s/m), no thrust", {}),
             ("lossless ground (c_ground = 0), no thrust", {"c_ground": 0.0})]
    for tau in (-2.0, -4.0, -6.0, -8.0):
        cases.append((f"the reconstruction with a stance thrust tau_stance = {tau} N m",
                      {"tau_stance": tau}))
    results = []
    for label, ov in cases:
        E, status, msg = apex_energies(model, ov)
        fp = find_fixed_point(hop_map(model, ov))
        results.append((label, ov, fp))
        print(f"--- {label}", file=out)
        print("    apex energies (J): " + ", ".join(f"{e:.2f}" for e in E)
              + ("" if status == 2 else f"  [{msg}]"), file=out)
        print(f"    {fp!r}", file=out)
        if fp.ok:
            print("    multipliers: " + ", ".join(f"{m:.6g}" for m in fp.multipliers), file=out)
    return results


if __name__ == "__main__":
    main()
