"""Bad input of the second trust pass (issue 18), as a user types it: every case ends with
exit status 2 and ONE line ``bondleg <command>: error: ...`` naming the flag, file, field
(and line) and what to do; never a traceback, an internal error, a hang or a silent result,
and no injected code runs (the payloads would create a file named PWNED).

The commands run in this process (``bondleg.cli.main``): the same code path as the console
script, without a new interpreter per case.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from bondleg.cli import main
from leg_models.examples import list_examples

FOURBAR = Path(list_examples()["fourbar"]).read_text()
SIM_MSD = ["simulate", "--model", "msd", "--t-end", "1", "--out", "o.csv"]
SWEEP_MSD = ["sweep", "--model", "msd", "--out", "s.csv", "--quiet"]
PWN = "__import__('os').system('touch PWNED')"


def _big():
    """A grid size below MAX_RUNS that this machine's memory cannot hold."""
    from sweep.design import BYTES_PER_RUN, MAX_RUNS, memory_bytes

    n = memory_bytes() // 4 // BYTES_PER_RUN + 1
    if n > MAX_RUNS:
        return MAX_RUNS + 1, "more than a sweep may run"
    return n, "more than a quarter of this machine's memory"


_N_BIG, _BIG_TEXT = _big()


def _check(argv, tmp_path, capsys, code, *texts):
    old = os.getcwd()
    os.chdir(tmp_path)
    try:
        rc = main(argv)
    finally:
        os.chdir(old)
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert rc == code, (rc, err)
    assert len(lines) == 1 and lines[0].startswith(f"bondleg {argv[0]}: error: "), err
    assert "internal error" not in err and "Traceback" not in err, err
    for t in texts:
        assert t in lines[0], (t, lines[0])
    assert not (tmp_path / "PWNED").exists()
    assert not (tmp_path / "o.csv").exists() and not (tmp_path / "s.csv").exists()
    return lines[0]


FLAGS = [
    (SIM_MSD + ["--set", "k=\u0664"], "non-ASCII character '\u0664' (U+0664)"),
    (SIM_MSD + ["--set", "k=1_000"], "'_' separators are not accepted"),
    (SIM_MSD + ["--x0", "v_mass=\u0661.5"], "non-ASCII"),
    (SIM_MSD + ["--t-end", "\u0664"], "is not a plain number"),
    (SIM_MSD + ["--max-steps", "\u0664"], "is not a whole number"),
    (SIM_MSD + ["--max-steps", "1_0"], "is not a whole number"),
    (SIM_MSD + ["--set", f"k={PWN}"], "is not a number"),
    (SWEEP_MSD + ["--vary", "k=1:9:1000000000"], "more than a sweep may run"),
    (SWEEP_MSD + ["--vary", "k=1:9:99999999999999999999"], "more than a sweep may run"),
    (SWEEP_MSD + [f"--vary=k=1:9:{_N_BIG}"], _BIG_TEXT),
    (SWEEP_MSD + ["--vary", "k=1:9:-5"], "must be at least 1"),
    (SWEEP_MSD + ["--vary", "k=1:9:\u0664"], "must be a whole number (ASCII digits)"),
    (SWEEP_MSD + ["--vary", "k=1,,2"], "an empty item in the list"),
    (SWEEP_MSD + ["--vary", "k=1,2,"], "an empty item in the list"),
    (SWEEP_MSD + ["--vary", "k=\u0664,5"], "non-ASCII"),
    (SIM_MSD + ["--zero", ",,,"], "`--zero ,,,`: an empty item in the list"),
    (SWEEP_MSD + ["--vary", "k=1:9:3", "--test", "v_mass,"], "`--test v_mass,`: an empty item"),
    (SWEEP_MSD + ["--subsets", "a,,b"], "`--subsets a,,b`: an empty item"),
    (["study", "--cases", "1,,2", "--out", "st"], "`--cases 1,,2`: an empty item"),
    (["robustness", "--n", "4", "--workers", "1000", "--out", "rb"], "local worker processes"),
    (["robustness", "--n", "4", "--ranges", "/dev/zero", "--out", "rb"], "not a regular file"),
    (SWEEP_MSD + ["--vary", "k=1_0,5"], "'_' separators"),
    (SWEEP_MSD + ["--sample", "lhs:4", "--range", "k=1:2", "--seed", "-1"],
     "`--seed -1`: must be a whole number from 0"),
    (SWEEP_MSD + ["--sample", "lhs:99999999999999999999", "--range", "k=1:2"],
     "more than a sweep may run"),
    (SWEEP_MSD + ["--vary", "k=1:9:3", "--workers", "1000"],
     f"at most {4 * (os.cpu_count() or 1)} local worker processes (4 per CPU"),
    (SWEEP_MSD + ["--vary", "k=1:9:3", "--scheduler", "/etc/passwd"],
     "not a Dask scheduler address"),
    (SWEEP_MSD + ["--vary", "k=1:9:3", "--scheduler", "http://x"],
     "not a Dask scheduler address"),
]


@pytest.mark.parametrize("argv, text", FLAGS, ids=[" ".join(a[2:])[-50:] for a, _ in FLAGS])
def test_bad_flags(argv, text, tmp_path, capsys):
    t0 = time.monotonic()
    _check(argv, tmp_path, capsys, 2, text)
    assert time.monotonic() - t0 < 10  # refused up front, not after allocating or waiting


def test_out_under_a_file_says_so(tmp_path, capsys):
    (tmp_path / "f").write_text("a file")
    _check(["simulate", "--model", "msd", "--out", "f/o.csv"], tmp_path, capsys, 2,
           "'f' is a file, not a directory")


@pytest.mark.parametrize("kind", ["/dev/zero", "fifo", "directory", "too large"])
def test_input_files_are_regular_and_bounded(kind, tmp_path, capsys):
    """--params /dev/zero, a FIFO (would block), a directory, a 2 MB file: refused at once."""
    if kind == "/dev/zero":
        path, text = "/dev/zero", "is not a regular file"
    elif kind == "fifo":
        path, text = str(tmp_path / "p.json"), "is not a regular file"
        os.mkfifo(path)
    elif kind == "directory":
        path, text = str(tmp_path / "d.json"), "is a directory"
        os.mkdir(path)
    else:
        path, text = str(tmp_path / "big.json"), "the limit is"
        Path(path).write_text('{"a": "' + "x" * 2_000_000 + '"}')
    t0 = time.monotonic()
    _check(["simulate", "--model", "linkage-leg", "--params", path, "--out", "o.csv"], tmp_path,
           capsys, 2, text)
    assert time.monotonic() - t0 < 10
    # the same for a model file and an equations file
    for name in ("m.toml", "e.json"):
        link = tmp_path / name
        if kind in ("/dev/zero", "fifo"):
            link.symlink_to(path)
        elif kind == "directory":
            link.mkdir()
        else:
            link.write_text("# " + "x" * (17 * 2**20))
        _check(["simulate", "--model", name, "--out", "o.csv"], tmp_path, capsys, 2, text)


def _fourbar(tmp_path, old, new, extra=""):
    text = FOURBAR if old is None else FOURBAR.replace(old, new, 1)
    assert old is None or text != FOURBAR
    (tmp_path / "bad.toml").write_text(text + extra)
    return ["simulate", "--model", "bad.toml", "--t-end", "0.1", "--out", "o.csv"]


MASS = "mass = 0.5"
TORQUE = 'torque = "2.0 - 0.5*crank_omega"'
MODEL_FILE = [
    (MASS, 'mass = "sqrt(-1)"', "", "bad.toml:14: `bodies.crank.mass`", "is not a real number"),
    (MASS, 'mass = "log(0)"', "", "bad.toml:14: `bodies.crank.mass`", "is not finite"),
    (MASS, 'mass = "1e300*1e300"', "", "`bodies.crank.mass`", "beyond the range of a double"),
    (MASS, 'mass = "exp(1000)"', "", "`bodies.crank.mass`", "is not finite"),
    (MASS, 'mass = "1e300*1e300*1e300"', "", "`bodies.crank.mass`", "beyond the range"),
    (MASS, 'mass = "0x10"', "", "`bodies.crank.mass`", "hexadecimal"),
    (MASS, 'mass = "1_000"', "", "`bodies.crank.mass`", "'_' digit separators"),
    (MASS, 'mass = 1e999', "", "`bodies.crank.mass`", "not finite"),
    (MASS, 'mass = nan', "", "`bodies.crank.mass`", "not finite"),
    (MASS, f'mass = "{PWN}"', "", "`bodies.crank.mass`", ""),
    ('inertia = "slender", points = { A', 'inertia = "sqrt(-2)", points = { A', "",
     "`bodies.crank.inertia`", "is not a real number"),
    (MASS, 'mass = "mb"', '\n[parameters]\nma = 0.1\nmb = "sqrt(ma - 1)"\n',
     "bad.toml:25: `parameters.mb`", "the value of `mb` is not a real number (ma = 0.1)"),
    (MASS, 'mass = "mb"', '\n[parameters]\nma = 1e200\nmb = "ma*ma"\n',
     "`parameters.mb`", "is not finite (ma = 1e+200)"),
    (TORQUE, 'torque = "sqrt(-1)"', "", "bad.toml:11: `torques[0].torque`",
     "is not a real number"),
    (TORQUE, 'torque = "log(0)"', "", "`torques[0].torque`", "is not finite"),
    (TORQUE, 'torque = "atan2(0, 0)"', "", "`torques[0].torque`", "is not a finite number"),
    (None, None, '\n[events.bad]\nexpression = "sqrt(-1)"\n', "bad.toml:24: "
     "`events.bad.expression`", "is not a real number"),
    (None, None, '\n[parameter_sets.s]\ncrank_m = 1e999\n', "`parameter_sets.s.crank_m`",
     "must be finite"),
]


@pytest.mark.parametrize("old, new, extra, where, text", MODEL_FILE,
                         ids=[f"{n or e.strip()[:30]}" for _, n, e, _, _ in MODEL_FILE])
def test_bad_numbers_in_a_model_file(old, new, extra, where, text, tmp_path, capsys):
    """Each value is checked as a number (finite, real, a double) before any code is made."""
    _check(_fourbar(tmp_path, old, new, extra), tmp_path, capsys, 2, where, text)


def _equations(tmp_path, edit=None, text=None):
    from bondleg.runtime import get_model

    d = get_model("msd").to_json_dict()
    if edit is not None:
        edit(d)
    (tmp_path / "eq.json").write_text(text(json.dumps(d)) if text else json.dumps(d))
    return ["simulate", "--model", "eq.json", "--t-end", "1", "--out", "o.csv"]


def _set(path, value):
    def edit(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return edit


EQUATIONS = [
    (None, lambda s: s.replace('"k": 4.0', '"k": 1e999'), "params.k must be a finite number"),
    (None, lambda s: s.replace('"k": 4.0', '"k": NaN'), "NaN is not a number"),
    (None, lambda s: s.replace('"k": 4.0', '"k": -Infinity'), "-Infinity is not a number"),
    (None, lambda s: s.replace('"k": 4.0', '"k": 4.0, "k": 5.0'), "the key 'k' is given twice"),
    (None, lambda s: s.replace('"t": "t"', '"t": "t", "t": "s"'), "the key 't' is given twice"),
    (_set(("extra",), 1), None, "unknown field 'extra'"),
    (_set(("output",), {}), None, "unknown field 'output' (did you mean 'outputs'?)"),
    (_set(("subexpressions",), [["sin", "k*2"]]), None, "'sin' is reserved"),
    (_set(("subexpressions",), [["pi", "k*2"]]), None, "'pi' is reserved"),
    (lambda d: d["params"].update(sqrt=1.0), None, "'sqrt' is reserved"),
    (_set(("states", 0), "where"), None, "'where' is reserved"),
    (_set(("name",), "msd; rm -rf /"), None, "field 'name' must be a model name"),
    (_set(("name",), 5), None, "field 'name' must be a model name"),
    (_set(("M", 0, 0), "0x10"), None, "hexadecimal"),
    (_set(("M", 0, 0), "m*1e300*1e300"), None, "beyond the range of a double"),
    (_set(("F", 0), "sqrt(-1)"), None, "is not a real number"),
    (_set(("F", 0), PWN), None, "F[0]"),
    (_set(("outputs", "x"), "log(0)"), None, "is not finite"),
    (None, lambda s: "\ufeff" + s, "not valid JSON"),
]


@pytest.mark.parametrize("edit, text, message", EQUATIONS, ids=[m[:40] for *_, m in EQUATIONS])
def test_bad_equations_json(edit, text, message, tmp_path, capsys):
    _check(_equations(tmp_path, edit, text), tmp_path, capsys, 2, "eq.json", message)


def test_a_duplicate_key_in_a_parameter_file(tmp_path, capsys):
    from leg_models.parameters import case_path

    text = case_path(3).read_text().replace('"format_version": 1,',
                                            '"format_version": 1, "format_version": 1,', 1)
    assert text.count('"format_version"') == 2
    (tmp_path / "dup.json").write_text(text)
    _check(["simulate", "--model", "linkage-leg", "--params", "dup.json", "--out", "o.csv"],
           tmp_path, capsys, 2, "dup.json", "the key 'format_version' is given twice in one object (line 3)")


def test_non_finite_default_of_a_graph_is_refused_before_code_is_made():
    """A Python caller's default of inf (what JSON 1e999 was) is named, and no kernel module
    is written (it would not import: 'inf' is not defined)."""
    from dataclasses import replace

    from bondgraph import BondGraph, I, One, Se, derive
    from codegen import CodegenError, compile_model
    from codegen import cache as kcache

    g = BondGraph("inf_default")
    g.param("F", 1.0)
    g.param("m", 1.0)
    g.add(Se("f", "F"), One("v"), I("mass", "m"))
    g.bond("f", "v")
    g.bond("v", "mass")
    system = derive(g)
    system = replace(system, param_defaults={**system.param_defaults, "m": float("inf")})
    n = kcache.STATS["generated"]
    with pytest.raises(CodegenError, match=r"parameter `m` of 'inf_default' has the default inf"):
        compile_model(system)
    assert kcache.STATS["generated"] == n


def test_an_expression_undefined_at_the_start_is_named(tmp_path, capsys):
    """torque = log(crank_theta) at crank_theta = 0: not "singular mass matrix" but the
    torque, with its file, field and line (exit 1: the run failed)."""
    argv = _fourbar(tmp_path, TORQUE, 'torque = "log(crank_theta)"')
    _check(argv, tmp_path, capsys, 1, "bad.toml:11: `torques[0].torque`: 'log(crank_theta)' is "
           "not finite at the initial state")
