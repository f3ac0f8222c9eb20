"""``python -m benchmarks.bench_fmu``: size and build time of the exported FMUs, and run times.

For the double pendulum and the Linkage Leg (with its lift-off and touchdown events):

* FMU size (bytes) and build time (s): ``codegen.export_fmu`` from the derived system
  (planning, C generation, the system C compiler, zip), median of ``--rounds``; and the
  whole command ``bondleg compile --model NAME --emit fmu`` in a fresh process (import,
  derivation, export).
* Run times (ms, medians, in one process): the Linkage Leg swing (0.63 s, rtol 1e-10)
  through bondleg's numba integrator (``CompiledModel.simulate``, and
  ``leg.simulate_phase`` around it); the FMU's C Dormand-Prince alone (one
  ``fmi2DoStep`` over the swing on a loaded instance); and ``fmpy.simulate_fmu`` as
  Co-Simulation (1 ms communication steps) and as Model Exchange (fmpy's CVode, rtol
  1e-12, Python callbacks), both including fmpy's unzip, load and recording.

Writes ``benchmarks/fmu_results.json``. Timings on a shared machine are noisy; compare
ratios taken in the same run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).parent


def _export(system, events, rounds):
    from codegen import export_fmu

    sizes, times = [], []
    for _ in range(rounds):
        with tempfile.TemporaryDirectory() as d:
            r = export_fmu(system, d, events=events)
            sizes.append(r.size_bytes)
            times.append(r.build_seconds)
    return sizes[-1], statistics.median(times)


def _cli(model):
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "bondleg.cli", "compile", "--model", model,
                        "--emit", "fmu", "--out", d], check=True, capture_output=True)
        return time.perf_counter() - t0


def _ms(fn, rounds):
    out = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(out)


def bench(rounds=3):
    import fmpy

    from bondleg import leg
    from bondleg.runtime import get_model
    from codegen import export_fmu
    from leg_models import linkage_leg as LL
    from leg_models.parameters import load_case

    res = {"rounds": rounds, "models": {}}
    for model, system, events in (("double-pendulum", get_model("double-pendulum"), None),
                                  ("linkage-leg", leg.leg_system(), leg.leg_events())):
        size, build = _export(system, events, rounds)
        res["models"][model] = {"fmu_bytes": size, "export_fmu_s": build,
                                "cli_compile_s": _cli(model)}
    lp = load_case(3)
    cm = leg.compiled_leg()
    pv, _ = leg.phase_inputs(lp, "swing")
    x0 = LL.initial_state(lp, "swing", cm.state_names)
    sv = {**pv, **{n: float(v) for n, v in zip(cm.state_names, x0, strict=True)},
          "event.liftoff.active": False, "event.touchdown.active": False}
    with tempfile.TemporaryDirectory() as d:
        path = str(export_fmu(leg.leg_system(), d, events=leg.leg_events()).path)
        leg.simulate_phase(3, "swing")  # warm
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(path)
        vr = {v.name: v for v in md.modelVariables}
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="b")
        slave.instantiate()
        reals = [k for k in sv if vr[k].type == "Real"] + ["solver.atol"]
        vals = [float(sv[k]) for k in reals[:-1]] + [1e-12]

        def one_step():
            slave.reset()
            slave.setupExperiment(tolerance=1e-10, startTime=0.0)
            slave.setReal([vr[k].valueReference for k in reals], vals)
            slave.setBoolean([vr["event.liftoff.active"].valueReference,
                              vr["event.touchdown.active"].valueReference], [False, False])
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            slave.doStep(0.0, lp.swing_duration)

        import numpy as np

        te = np.arange(int(round(lp.swing_duration / 1e-3)) + 1) * 1e-3
        p = cm.params(**pv)
        run = {
            "fmu_c_dopri5_one_step_ms": _ms(one_step, rounds),
            "bondleg_numba_ms": _ms(lambda: cm.simulate(x0, te, p, events=False, rtol=1e-10,
                                                        atol=1e-12), rounds),
            "bondleg_simulate_phase_ms": _ms(lambda: leg.simulate_phase(3, "swing"), rounds),
            "fmu_cs_ms": _ms(lambda: fmpy.simulate_fmu(
                path, fmi_type="CoSimulation", stop_time=lp.swing_duration, output_interval=1e-3,
                start_values={**sv, "solver.atol": 1e-12}, relative_tolerance=1e-10,
                output=list(cm.state_names)), rounds),
            "fmu_me_cvode_ms": _ms(lambda: fmpy.simulate_fmu(
                path, fmi_type="ModelExchange", stop_time=lp.swing_duration,
                output_interval=1e-3, start_values=sv, relative_tolerance=1e-12,
                output=list(cm.state_names)), rounds),
        }
        slave.terminate()
        slave.freeInstance()
    res["linkage_leg_swing"] = run
    (HERE / "fmu_results.json").write_text(json.dumps(res, indent=1))
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    res = bench(ap.parse_args(argv).rounds)
    for model, r in res["models"].items():
        print(f"{model:16s} FMU {r['fmu_bytes'] / 1000:7.1f} kB   export_fmu {r['export_fmu_s']:5.2f} s"
              f"   bondleg compile --emit fmu {r['cli_compile_s']:5.2f} s")
    s = res["linkage_leg_swing"]
    b = s["bondleg_numba_ms"]
    print(f"Linkage Leg swing: bondleg {b:.2f} ms, FMU's C DOPRI5 (one doStep) "
          f"{s['fmu_c_dopri5_one_step_ms']:.2f} ms ({s['fmu_c_dopri5_one_step_ms'] / b:.2f}x); "
          f"fmpy.simulate_fmu CS {s['fmu_cs_ms']:.1f} ms "
          f"({s['fmu_cs_ms'] / b:.1f}x), FMU ME/CVode {s['fmu_me_cvode_ms']:.1f} ms "
          f"({s['fmu_me_cvode_ms'] / b:.1f}x)")


if __name__ == "__main__":
    main()
