"""One status table: codegen.status owns every status number, and one retry rule."""

import re
from pathlib import Path

import numpy as np

from codegen import _abi
from codegen.status import MESSAGES, RETRYABLE, Status, message, retry_mask, should_retry

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("bondgraph", "codegen", "reduction", "bondleg", "leg_models")
OWNER = ROOT / "codegen" / "status.py"

#: a status number written down outside the table: an assignment to a status name, a
#: comparison of a status with a literal, or a message table
PATTERNS = [
    re.compile(r"^\s*(STATUS|ST)_[A-Z0-9_]*\s*=\s*-?\d+\b", re.M),
    re.compile(r"status\w*\]?\s*(==|!=|<=|>=)\s*-\d+"),
    re.compile(r"status\w*\s*=\s*-\d+"),
    re.compile(r"status\w*\s+(not\s+)?in\s*\(\s*-\d"),
    re.compile(r"^\s*MESSAGES\s*=\s*\{", re.M),
]


def test_no_other_module_defines_a_status_number():
    found = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if path == OWNER:
                continue
            text = path.read_text(encoding="utf-8")
            for pat in PATTERNS:
                for m in pat.finditer(text):
                    line = text.count("\n", 0, m.start()) + 1
                    found.append(f"{path.relative_to(ROOT)}:{line}: {m.group(0).strip()}")
    assert not found, "status numbers outside codegen/status.py:\n" + "\n".join(found)


def test_the_patterns_catch_what_they_should():
    """The grep test would fail on the old definitions (they used to be in three places)."""
    old = ("STATUS_SINGULAR_CONFIGURATION = -6\nSTATUS_INVALID = -6\n"
           "ST_SINGULAR = -1\nif r.status != -6:\n r = _replace(r, status=-10)\n")
    hits = sum(len(p.findall(old)) for p in PATTERNS)
    assert hits == 5


def test_every_status_has_a_message_and_distinct_number():
    assert set(MESSAGES) == set(Status)
    assert len({int(s) for s in Status}) == len(Status)
    assert message(-6) == "Singular configuration"
    assert message(-99) == "unknown status -99"
    # a four-bar folding flat is a singular configuration, not an invalid parameter point
    assert Status.SINGULAR_CONFIGURATION != Status.INVALID_PARAMETERS


def test_the_compiled_side_reads_the_same_numbers():
    for name in dir(_abi):
        if name.startswith("ST_"):
            v = getattr(_abi, name)
            assert v in {int(s) for s in Status}, name


def test_one_retry_rule():
    assert {int(s) for s in RETRYABLE} == {-1, -2, -3, -4, -5}
    for s in Status:
        assert should_retry(s) == (s in RETRYABLE)
        assert should_retry(int(s)) == (s in RETRYABLE)
    got = retry_mask(np.array([0, 1, 2, -1, -2, -3, -4, -5, -6, -7, -10, -11, -12, -13, -14, -15]))
    assert got.tolist() == [False] * 3 + [True] * 5 + [False] * 8
