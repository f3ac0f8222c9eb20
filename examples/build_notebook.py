"""Rebuild and execute ``examples/see_it_move.ipynb`` (``python examples/build_notebook.py``).

The notebook is committed executed; its volatile parts (execution times, kernel and
language versions) are removed by :func:`clean`, which the tests use too.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
NOTEBOOK = HERE / "see_it_move.ipynb"

CELLS = [
    ("md", """# See it move: bondleg in a notebook

A model shows its equations, parameters, states and bond graph; a run shows a summary and a small
plot. `Run.plot()` draws the states (angles in degrees) and the paths of the model's points,
`Run.to_pandas()` gives a DataFrame, `Run.animate()` writes a movie, an HTML player or a still,
and the energy outputs close the balance of power in, power dissipated and stored energy."""),
    ("code", """%matplotlib inline
from bondleg import load_model

dp = load_model("double-pendulum")
dp"""),
    ("code", """run = dp.simulate(t_end=3.0, outputs="energy")
run"""),
    ("code", """df = run.to_pandas()
df[["t", "link1_theta", "link2_theta", "energy_kinetic", "energy_potential", "energy_total"]].head()"""),
    ("md", """The double pendulum has no damper and no motor: its total energy stays constant to the
integrator's tolerance, and the balance `energy_rate = power_in - power_dissipated` closes."""),
    ("code", """from bondleg.energy import balance

E = df["energy_total"]
b = balance(run)
print(f"total energy varies by {E.max() - E.min():.1e} J out of {abs(E.iloc[0]):.3f} J")
print("balance closes to 1e-12 of the peak power:", b["relative"] < 1e-12)"""),
    ("md", """## One step of the Linkage Leg (the paper's Fig. 4)

Swing until the toe touches the ground, then stance on the toe-ground model until lift-off.
The plot's last panels are the paths of the toe and the hip."""),
    ("code", """leg = load_model("linkage-leg")
step = leg.simulate("step", params=3, outputs="energy")
print(f"touchdown at {step.t_events['touchdown'][0]:.3f} s, lift-off at {step.t_events['liftoff'][0]:.3f} s")
step.plot()"""),
    ("code", """b = balance(step)
print(f"peak power {b['peak']:.0f} W (the ground damper at touchdown); "
      f"balance closes to 1e-8 of it: {b['relative'] < 1e-8}")"""),
    ("md", """## Watch it move

`animate` writes `.mp4` (with ffmpeg), `.gif`, a self-contained `.html` player, or one frame as
`.png`; `trace` names points to draw the paths of."""),
    ("code", """from IPython.display import Image

step.animate("step.html", trace=["toe", "hip"])
step.animate("step_frame.png", trace=["toe", "hip"], at=0.70)
Image("step_frame.png", width=520)"""),
    ("md", """## The compiled kernels in your own numba code

`compiled().kernels.rhs` is a numba function `rhs(t, x, u, p, xdot) -> status` (0, or 1 + the
index of a state whose mass-matrix pivot is singular); other numba code calls it directly, here
a fixed-step explicit Euler loop for the double pendulum."""),
    ("code", """import numba
import numpy as np

cm = dp.compiled()
rhs = cm.kernels.rhs
u0 = np.zeros(max(cm.n_inputs, 1))


@numba.njit
def euler(x, p, dt, n):
    xdot = np.empty_like(x)
    for _ in range(n):
        if rhs(0.0, x, u0, p, xdot) != 0:
            break
        x = x + dt * xdot
    return x


x0 = dp.initial_state()
x_euler = euler(x0.copy(), cm.params(), 1e-5, 100_000)
x_dopri = dp.simulate(t_end=1.0, rtol=1e-10, atol=1e-12).x[-1]
print("Euler (dt 1e-5, first order) vs Dormand-Prince after 1 s, within 0.01 rad:",
      bool(np.max(np.abs(x_euler - x_dopri)) < 0.01))"""),
]


def build():
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.metadata = {"kernelspec": {"name": "python3", "display_name": "Python 3",
                                  "language": "python"},
                   "language_info": {"name": "python"}}
    for kind, src in CELLS:
        nb.cells.append(nbformat.v4.new_markdown_cell(src) if kind == "md"
                        else nbformat.v4.new_code_cell(src))
    for i, c in enumerate(nb.cells):
        c["id"] = f"cell-{i:02d}"
    return nb


def execute(nb, cwd, timeout: int = 900):
    from nbclient import NotebookClient

    NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={
        "metadata": {"path": str(cwd)}}).execute()
    return nb


def clean(nb):
    """Remove what changes from run to run: execution times and the kernel's versions."""
    nb.metadata = {"kernelspec": nb.metadata.get("kernelspec", {}),
                   "language_info": {"name": "python"}}
    for c in nb.cells:
        c.metadata.pop("execution", None)
        outs = []
        for o in c.get("outputs", []):
            o.get("metadata", {}).pop("execution", None)
            if o.get("output_type") == "stream" and o.get("name") == "stderr" and \
                    o.get("text", "").startswith("bondleg: "):
                continue  # compile notices: they depend on what the kernel cache holds
            outs.append(o)
        if c.cell_type == "code":
            c.outputs = outs
    return nb


def main() -> int:
    import nbformat

    nb = build()
    with tempfile.TemporaryDirectory() as tmp:
        execute(nb, tmp)
    nbformat.write(clean(nb), NOTEBOOK)
    print(f"wrote {NOTEBOOK}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
