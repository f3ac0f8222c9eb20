"""The gait references themselves: isolated from the project, and checked against closed forms,
sympy's Lagrange equations, conservation laws and literature values."""

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.reference import bouncing_contact as bc
from tests.reference import compass_walker as cw
from tests.reference import slip_runner as slip

ROOT = Path(__file__).resolve().parents[2]
REFS = [ROOT / "tests" / "reference" / f for f in
        ("slip_runner.py", "compass_walker.py", "bouncing_contact.py")]
PROJECT = {"bondgraph", "codegen", "leg_models", "reduction", "bondleg", "gaits"}


def _imports(path: Path) -> set:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            found.add("." * node.level + (node.module or "").split(".")[0])
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "") == "__import__":
            found.add("__import__()")
        elif isinstance(node, ast.Attribute) and node.attr == "import_module":
            found.add("importlib.import_module")
    return found


@pytest.mark.parametrize("path", REFS, ids=lambda p: p.name)
def test_references_import_only_numpy_and_scipy(path):
    allowed = {"__future__", "math", "dataclasses", "numpy", "scipy"}
    found = _imports(path)
    assert found <= allowed, f"{path.name} imports {sorted(found - allowed)}"


_BLOCKED = """
import importlib.abc, sys
BLOCKED = {blocked!r}

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"blocked: {{name}}")
        return None

sys.meta_path.insert(0, Block())
from tests.reference import slip_runner as s, compass_walker as w, bouncing_contact as b
r = s.stride((0.0, 1.0, 5.0, 0.0), s.params())
q = w.step(w.GUESS, w.params(), rtol=1e-9, atol=1e-9)
c = b.closed_form(-3.0, 1.0, 1e4, 20.0, 9.81)
loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
print(repr((float(r.state[1]), float(q.state[2]), c.duration, loaded)))
"""


def test_references_run_with_the_project_blocked():
    proc = subprocess.run([sys.executable, "-c", _BLOCKED.format(blocked=PROJECT)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600,
                          env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    y, w, tc, loaded = ast.literal_eval(proc.stdout.strip().splitlines()[-1])
    assert loaded == []
    assert y == float(slip.stride((0.0, 1.0, 5.0, 0.0), slip.params()).state[1])
    assert w == float(cw.step(cw.GUESS, cw.params(), rtol=1e-9, atol=1e-9).state[2])
    assert tc == bc.closed_form(-3.0, 1.0, 1e4, 20.0, 9.81).duration


# ------------------------------------------------------------------------------------ SLIP
def test_slip_stride_conserves_energy_and_lands_on_the_section():
    p = slip.params(20000.0, math.radians(68.0))
    s = np.array([0.0, 1.0, 5.0, 0.0])
    E0 = slip.energy(s, p)
    for _ in range(5):
        r = slip.stride(s, p)
        assert r.status == 0 and r.state[3] == 0.0
        s = r.state
    assert abs(slip.energy(s, p) - E0) < 1e-9 * E0  # measured 3e-12 relative
    # the touchdown height and the phase order
    r = slip.stride((0.0, 1.0, 5.0, 0.0), p)
    assert r.t_descent == pytest.approx(math.sqrt(2 * (1.0 - math.sin(math.radians(68))) / 9.81),
                                        rel=1e-10)
    assert r.foot_x == pytest.approx(5.0 * r.t_descent + math.cos(math.radians(68)), rel=1e-10)
    assert slip.stride((0.0, 0.9, 5.0, 0.0), p).status == 1  # apex below touchdown height


# ------------------------------------------------------------------------------ compass walker
def test_walker_lagrangian_equals_sympy_lagrange_equations(rng):
    sp = pytest.importorskip("sympy")
    me = pytest.importorskip("sympy.physics.mechanics")
    th1, th2 = me.dynamicsymbols("th1 th2")
    w1, w2 = me.dynamicsymbols("th1 th2", 1)
    m, mh, a, b, g = sp.symbols("m m_h a b g", positive=True)
    l = a + b
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    H = O.locatenew("H", l * (sp.sin(th1) * N.x + sp.cos(th1) * N.y))
    S = O.locatenew("S", a * (sp.sin(th1) * N.x + sp.cos(th1) * N.y))
    W = H.locatenew("W", -b * (sp.sin(th2) * N.x + sp.cos(th2) * N.y))
    parts = []
    for name, pt, mass in (("h", H, mh), ("s", S, m), ("w", W, m)):
        pt.set_vel(N, pt.pos_from(O).dt(N))
        pa = me.Particle(name, pt, mass)
        pa.potential_energy = mass * g * pt.pos_from(O).dot(N.y)
        parts.append(pa)
    L = me.Lagrangian(N, *parts)
    lm = me.LagrangesMethod(L, [th1, th2])
    lm.form_lagranges_equations()
    Ms = sp.lambdify((th1, th2, m, mh, a, b, g), lm.mass_matrix)
    Fs = sp.lambdify((th1, th2, w1, w2, m, mh, a, b, g), lm.forcing)
    p = cw.params()
    for _ in range(5):
        q = rng.uniform(-0.6, 0.6, 2)
        qd = rng.uniform(-2, 2, 2)
        args = (p[0], p[1], p[2], p[3], p[5])
        assert np.allclose(cw.mass_matrix(q, p), np.array(Ms(*q, *args), float), atol=1e-13)
        assert np.allclose(cw.forcing(q, qd, p), np.array(Fs(*q, *qd, *args), float).ravel(),
                           atol=1e-12)


def test_walker_impact_law(rng):
    p = cw.params()
    gam = float(p[4])
    for _ in range(5):
        phi = rng.uniform(0.15, 0.35)
        s = np.array([gam + phi, gam - phi, rng.uniform(0.8, 1.8), rng.uniform(0.5, 2.5)])
        imp = cw.impact(s, p)
        assert imp.energy_lost >= 0.0
        assert imp.normal_impulse > 0.0 and imp.trailing_normal_speed > 0.0
        # the landing foot stops: J qfd+ = 0
        qf = np.array([math.sin(s[0]), math.cos(s[0]), s[0], s[1]])
        J = np.array([[1, 0, 0, -math.cos(s[1])], [0, 1, 0, math.sin(s[1])]])
        assert np.allclose(J @ imp.qfd_plus, 0.0, atol=1e-13)
        # the impulse acts at the landing foot: angular momentum about it is conserved
        foot = qf[:2] - np.array([math.sin(s[1]), math.cos(s[1])])
        before = _angular_momentum(qf, imp.qfd_minus, p, foot)
        assert _angular_momentum(qf, imp.qfd_plus, p, foot) == pytest.approx(before, abs=1e-12)
        # after the swap the hip moves as the new stance leg says
        th, w = imp.state_after[0], imp.state_after[2]
        assert np.allclose(imp.qfd_plus[:2], [math.cos(th) * w, -math.sin(th) * w], atol=1e-13)


def _angular_momentum(qf, qfd, p, about):
    """Angular momentum of the hip and the two leg masses about the point `about`."""
    m, mh, b = p[0], p[1], p[3]
    parts = [(mh, qf[:2], qfd[:2])]
    for k in (2, 3):
        u = np.array([math.sin(qf[k]), math.cos(qf[k])])
        du = np.array([math.cos(qf[k]), -math.sin(qf[k])]) * qfd[k]
        parts.append((m, qf[:2] - b * u, qfd[:2] - b * du))
    return sum(mass * ((r - about)[0] * v[1] - (r - about)[1] * v[0]) for mass, r, v in parts)


def test_walker_stance_conserves_energy():
    p = cw.params()
    from scipy.integrate import solve_ivp

    sol = solve_ivp(cw.rhs, (0.0, 0.7), cw.GUESS, method="DOP853", args=(p,), rtol=1e-12,
                    atol=1e-12, dense_output=True)
    E = [cw.energy(sol.sol(t), p) for t in np.linspace(0, 0.7, 8)]
    assert max(E) - min(E) < 1e-10 * abs(E[0])


@pytest.mark.slow
def test_walker_gait_matches_goswami_and_balances_energy():
    # Goswami, Thuilot & Espiau report (their g = 9.8, angles mirrored: they walk in -x) the
    # stable period-one gait at 3 degrees as theta_s = 0.2187, theta_ns = -0.3234 rad,
    # rates -1.0918 and -0.3772 rad/s just after heel strike
    fp98 = cw.fixed_point(cw.params(g=9.8))
    assert np.allclose(fp98.state, [-0.2187, 0.3234, 1.0918, 0.3772], atol=5e-4), fp98.state
    fp = cw.fixed_point(cw.params())
    assert fp.residual < 1e-12
    assert np.all(np.abs(fp.multipliers) < 1.0)  # the stable period-one gait
    # over one step the impact loses what the descent along the slope gains
    drop = (2 * 5.0 + 10.0) * 9.81 * fp.step_length * math.sin(math.radians(3.0))
    assert fp.impact.energy_lost == pytest.approx(drop, rel=1e-9)


# ------------------------------------------------------------------------------ bouncing mass
@pytest.mark.parametrize("g", [0.0, 9.81])
def test_bouncing_contact_against_its_closed_form(g):
    m, k, c = 1.0, 1e4, 20.0
    if g == 0.0:
        # without gravity: drop from rest is impossible; touch down at -2 m/s
        cf = bc.closed_form(-2.0, m, k, c, 0.0)
        wd = math.sqrt(k / m - (c / 2 / m) ** 2)
        assert cf.duration == pytest.approx((math.pi - math.atan2(c * wd, k - c * c / 2 / m)) / wd,
                                            rel=1e-14)
        # the restitution does not depend on the touchdown speed
        assert bc.closed_form(-7.0, m, k, c, 0.0).restitution == pytest.approx(cf.restitution,
                                                                               rel=1e-12)
        assert cf.y_release < 0 < cf.v_release  # released before the ground level
        return
    run = bc.simulate(0.5, m, k, c, g, 3)
    v0 = -math.sqrt(2 * g * 0.5)
    assert run.min_force >= 0.0
    for n, ct in enumerate(run.contacts):
        cf = bc.closed_form(v0, m, k, c, g)
        assert ct.duration == pytest.approx(cf.duration, abs=1e-12)
        assert ct.v_release == pytest.approx(cf.v_release, rel=1e-10)
        assert ct.y_release == pytest.approx(cf.y_release, rel=1e-9)
        assert ct.restitution == pytest.approx(cf.restitution, rel=1e-10)
        assert ct.max_penetration == pytest.approx(cf.max_penetration, rel=1e-10)
        # the next apex is ballistic from the release state; the next touchdown speed too
        apex = run.apexes[n + 1]
        assert apex == pytest.approx(ct.y_release + ct.v_release ** 2 / (2 * g), rel=1e-10)
        v0 = -math.sqrt(2 * g * apex)
