"""Names in generated C (issue 12): literals, comments and identifiers, checked by a C compiler.

Reference: the C compiler itself. Every string goes into one program, once as a literal
(which the program prints back byte for byte) and once inside a comment; a string that
escaped either would change the output or fail the build (`#error`).
"""

from __future__ import annotations

import json
import subprocess
import zipfile

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bondgraph.errors import ModelError
from bondgraph.system import DerivedSystem
from bondleg.runtime import get_model
from codegen import CodegenError
from codegen._cbuild import find_compiler
from codegen._printers import check_c_text
from codegen.c_export import c_comment, c_identifier, c_string, check_c_names

NASTY = ["*/", '"', "\\", "\n", "\r\n", "??/", "??=", "/*", "//", "#error x", "%s%n", "\x00",
         "é", "\u2028", "\U0001f600", "a\\\nb", "'", "*/ #error broke out /*"]


def _roundtrip(tmp_path, texts):
    lits = ",\n".join(c_string(t) for t in texts)
    comments = "\n".join(f"/* {c_comment(t)} */" for t in texts)
    src = (f"#include <stdio.h>\n#include <string.h>\n{comments}\n"
           f"static const char *const s[] = {{{lits}}};\n"
           "int main(void) { for (unsigned i = 0; i < sizeof s / sizeof *s; ++i) "
           "{ fwrite(s[i], 1, strlen(s[i]), stdout); putchar(0); } return 0; }\n")
    (tmp_path / "t.c").write_text(src)
    cc = find_compiler()
    subprocess.run([*cc, "-std=c99", "-Wall", "-Werror", "-o",
                    str(tmp_path / "t"), str(tmp_path / "t.c")], check=True, capture_output=True)
    out = subprocess.run([str(tmp_path / "t")], capture_output=True, check=True).stdout
    return out.split(b"\0")[:-1]


def test_literals_and_comments_hold_hostile_text(tmp_path):
    got = _roundtrip(tmp_path, NASTY)
    # C strings end at NUL: the literal keeps everything before it
    assert got == [t.encode("utf-8").split(b"\0")[0] for t in NASTY]


@settings(max_examples=25, deadline=None)
@given(st.lists(st.text(min_size=0, max_size=40), min_size=1, max_size=20))
def test_any_text_survives_a_literal_and_a_comment(tmp_path_factory, texts):
    texts = [t.replace("\0", "") for t in texts]
    got = _roundtrip(tmp_path_factory.mktemp("lit"), texts)
    assert got == [t.encode("utf-8") for t in texts]


def test_identifiers_are_sanitised_and_clashes_refused():
    assert c_identifier("double-pendulum") == "double_pendulum"
    assert c_identifier("int") == "m_int" and c_identifier("2x") == "m_2x"
    assert c_identifier("a */ b") == "a____b"
    with pytest.raises(CodegenError, match="`a.b` and `a_b` both become the C identifier `a_b`"):
        check_c_names("state", ["a.b", "a_b"])


def test_printed_expressions_hold_only_generated_names():
    assert check_c_text("xs_0*sin(ps_2) + M_PI") == "xs_0*sin(ps_2) + M_PI"
    for bad in ("system(x)", "xs_0 /* */", 'xs_0 + "a"', "xs_0; exit(1)", "__builtin_trap()"):
        with pytest.raises(CodegenError, match="refusing to write C code"):
            check_c_text(bad)


def test_fmu_and_simulator_sources_compile_without_warnings(tmp_path):
    """-Wall -Wextra -pedantic -Werror over everything the exports write."""
    import codegen
    from codegen.fmu import fmi2_headers

    system = get_model("double-pendulum")
    r = codegen.export_fmu(system, tmp_path / "fmu")
    with zipfile.ZipFile(r.path) as zf:
        zf.extractall(tmp_path / "x")
    src = tmp_path / "x" / "sources"
    cc = find_compiler()
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror"]
    subprocess.run([*cc, *flags, "-fPIC", "-shared", "-I", str(src), "-I", str(fmi2_headers()),
                    *map(str, sorted(src.glob("*.c"))), "-o", str(tmp_path / "f.so"), "-lm"],
                   check=True)
    files = codegen.export_c(system, tmp_path / "sim", with_integrator=True)
    c_files = [str(p) for p in files["files"] if p.suffix == ".c"]
    subprocess.run([*cc, *flags, *c_files, "-o", str(tmp_path / "sim.exe"), "-lm"], check=True)


def test_json_contract_carries_units_and_value_references():
    system = get_model("double-pendulum")
    d = json.loads(json.dumps(system.to_json_dict()))
    assert d["units"] == {"l1": "m", "l2": "m", "m1": "kg", "m2": "kg", "J1": "kg m^2",
                          "J2": "kg m^2", "g": "m/s^2"}
    assert d["value_references"] == {"state": 0, "derivative": 4, "param": 8, "input": 15,
                                     "output": 15, "end": 15 + len(system.outputs)}
    back = DerivedSystem.from_json_dict(d)
    assert back.param_units == system.param_units
    for bad, words in (({**d, "units": {"nope": "kg"}}, "units.nope names no parameter"),
                       ({**d, "units": {"m1": "kg\n"}}, "short printable string"),
                       ({**d, "units": ["kg"]}, "'units' must be an object")):
        with pytest.raises(ModelError, match=words):
            DerivedSystem.from_json_dict(bad)
