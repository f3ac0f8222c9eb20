"""Bit-identity check of the compiled integrators across a change of their code.

``python -m benchmarks.bit_identity save FILE.npz`` runs representative models through the
public API (every method, events, input-table knots, the closed-chain singularity indicator,
the parallel batch, a hybrid runner's strides) and saves every array of the results; ``... compare FILE.npz`` runs them
again and compares exactly (``np.array_equal``, NaN equal to NaN), printing the first
difference of each array that differs. Exit status 0 when everything is bit-identical.
"""

from __future__ import annotations

import sys

import numpy as np


def _record(out: dict, name: str, r) -> None:
    out[f"{name}.t"] = np.asarray(r.t)
    out[f"{name}.x"] = np.asarray(r.x)
    if getattr(r, "y", None) is not None:
        out[f"{name}.y"] = np.asarray(r.y)
    out[f"{name}.status"] = np.asarray(r.status)
    for attr in ("n_rhs", "n_steps", "n_rejected", "n_jac", "t_reached"):
        if hasattr(r, attr):
            out[f"{name}.{attr}"] = np.asarray(getattr(r, attr))
    evs = r.t_events if isinstance(r.t_events, dict) else {}
    for k, v in evs.items():
        out[f"{name}.ev.{k}.t"] = np.asarray(v)
        out[f"{name}.ev.{k}.x"] = np.asarray(r.x_events[k])


def runs() -> dict:
    """Every case's arrays, by name."""
    from codegen import compile_model
    from tests.codegen import systems as S

    out: dict = {}
    dp = compile_model(S.double_pendulum())
    x0 = np.array([1.2, -0.4, 0.0, 0.3])
    te = np.linspace(0.0, 2.0, 41)
    for m in ("dopri5", "rosenbrock23", "radau5"):
        _record(out, f"dp.{m}", dp.simulate(x0, te, outputs=True, method=m, rtol=1e-8,
                                            atol=1e-10))
    P = np.tile(dp.default_params(), (5, 1))
    P[:, 1] = np.linspace(0.2, 1.5, 5)
    for m in ("dopri5", "radau5"):
        b = dp.simulate_batch(x0, te, P, outputs=True, method=m)
        _record(out, f"dp.batch.{m}", b)
        out[f"dp.batch.{m}.n_out"] = b.n_out
    ball = compile_model(S.bouncing_ball(), events={
        "ground": {"expr": "h", "terminal": True, "direction": -1},
        "apex": {"expr": "v", "terminal": False, "direction": -1}})
    for m in ("dopri5", "rosenbrock23", "radau5"):
        _record(out, f"ball.{m}", ball.simulate([1.0, 2.0], np.linspace(0, 3, 31),
                                                outputs=True, method=m))
    rlc = compile_model(S.rlc())
    ut = np.array([0.0, 2e-4, 5e-4, 7e-4, 1e-3])
    uv = np.array([[0.0], [1.0], [1.0], [-2.0], [0.5]])
    for m in ("dopri5", "rosenbrock23", "radau5"):
        _record(out, f"rlc.{m}", rlc.simulate([0.0, 0.0], np.linspace(0, 1e-3, 23),
                                              u=(ut, uv), outputs=True, method=m))
    rob = compile_model(S.robertson())
    for m in ("rosenbrock23", "radau5"):
        _record(out, f"robertson.{m}", rob.simulate([1.0, 0.0, 0.0], np.logspace(-6, 2, 17),
                                                    method=m, rtol=1e-6, atol=1e-10))
    from bondleg.runtime import load_model

    leg = load_model("linkage-leg")
    _record(out, "leg.swing", leg.simulate("swing", 3))
    _record(out, "leg.stance", leg.simulate("stance", 3))
    _record(out, "leg.swing.radau5", leg.simulate("swing", 3, method="radau5"))
    _record(out, "leg.flat", leg.simulate("swing", 3, zero=["m1", "m2", "m3", "m4", "mrobot"],
                                          retry_stiff=False))
    cm = leg.compiled()
    run = leg.prepare("swing", 3)
    Pl = np.tile(run["p"], (4, 1))
    Pl[:, cm.param_index["kp"]] *= np.linspace(0.5, 1.5, 4)
    b = cm.simulate_batch(run["x0"], run["t_eval"], Pl, u=run["u"], events=run["events"],
                          outputs=True)
    _record(out, "leg.batch", b)
    _hybrid(out)
    return out


def _hybrid(out: dict) -> None:
    """The SLIP runner of tests/codegen/hybrid_models.py: mode transitions with resets, a
    section event, every method, one run and a strides batch on threads."""
    from codegen import compile_model
    from codegen.hybrid import compile_hybrid
    from tests.codegen import hybrid_models as H

    system, events, hybrid = H.slip()
    cm = compile_model(system, events=events)
    hy = compile_hybrid(cm, hybrid, system)
    p = cm.params(alpha=1.19)
    x0 = np.array([0.0, 1.0, 5.0, 0.0])
    X0 = np.tile(x0, (6, 1))
    X0[:, 1] += np.linspace(0.0, 0.02, 6)
    for m in ("dopri5", "rosenbrock23", "radau5"):
        r = hy.simulate(x0, np.linspace(0.0, 2.0, 41), p, strides=2, method=m, rtol=1e-8,
                        atol=1e-10)
        _record(out, f"slip.{m}", r)
        out[f"slip.{m}.mode"] = np.asarray(r.mode)
        s = hy.strides(X0, p, n=2, method=m, rtol=1e-8, atol=1e-10)
        for attr in ("x", "t", "status", "t_sections", "x_sections", "x_final", "t_final",
                     "final_mode", "n_rhs", "n_steps", "n_transitions"):
            out[f"slip.strides.{m}.{attr}"] = np.asarray(getattr(s, attr))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2 or argv[0] not in ("save", "compare"):
        print("usage: python -m benchmarks.bit_identity save|compare FILE.npz", file=sys.stderr)
        return 2
    got = runs()
    if argv[0] == "save":
        np.savez(argv[1], **got)
        print(f"saved {len(got)} arrays to {argv[1]}")
        return 0
    ref = dict(np.load(argv[1]))
    bad = 0
    for k in sorted(set(ref) | set(got)):
        if k not in got or k not in ref:
            print(f"{k}: only in {'the reference' if k in ref else 'this run'}")
            bad += 1
            continue
        a, b = ref[k], got[k]
        if a.shape != b.shape or not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
            bad += 1
            if a.shape != b.shape:
                print(f"{k}: shape {a.shape} -> {b.shape}")
            else:
                i = np.argwhere(~((a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f"
                                  else a == b))[0]
                print(f"{k}: first difference at {tuple(i)}: {a[tuple(i)]!r} -> {b[tuple(i)]!r}")
    print(f"{len(ref)} arrays compared, {bad} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
