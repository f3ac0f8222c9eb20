"""The README runs as written: every Python block, and every shell line, as a new user would.

Python blocks run in a fresh interpreter from the repository's root; shell lines run in a
temporary directory (the README's TOML block saved there as `fourbar.toml`, as it says), with
small arguments added only where a line would run the whole study. The performance numbers
the README quotes are the committed benchmark results' (see `benchmarks/readme.py`).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()

#: shell lines that run for minutes, with the small arguments the test adds
SMALL = {
    "bondleg study --out results/": ["--cases", "3", "--phases", "stance", "--no-sensitivity",
                                     "--no-reduced", "--quiet"],
    "bondleg robustness": ["--n", "2", "--quiet"],
}


def _blocks(text, lang):
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["MPLBACKEND"] = "Agg"
    return env


PY_BLOCKS = _blocks(README, "python")


@pytest.mark.parametrize("code", PY_BLOCKS, ids=[f"python-{i}" for i in range(len(PY_BLOCKS))])
def test_python_block_runs(code, tmp_path):
    if "fmu/double_pendulum.fmu" in code:  # it says what to run first
        subprocess.run([sys.executable, "-m", "bondleg.cli", "compile", "--model",
                        "double-pendulum", "--emit", "fmu", "--out", str(tmp_path / "fmu")],
                       check=True, env=_env(), capture_output=True)
        code = code.replace('"fmu/double_pendulum.fmu"', repr(str(tmp_path / "fmu" /
                                                                 "double_pendulum.fmu")))
    bindir = str(Path(sys.executable).parent)
    env = _env()
    env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Traceback" not in r.stderr


def _shell_lines():
    lines = []
    for block in _blocks(README, "sh"):
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            if line.startswith("bondleg "):
                lines.append(line)
    return lines


SH_LINES = _shell_lines()


def test_shell_lines_run(tmp_path):
    """Every `bondleg` line of the README, in order, in one directory (later lines may use the
    files earlier ones wrote, as in a terminal)."""
    toml = [b for b in _blocks(README, "toml") if 'name = "my-fourbar"' in b]
    assert toml, "the README's model file"
    (tmp_path / "fourbar.toml").write_text(toml[0])
    exe = str(Path(sys.executable).parent / "bondleg")
    assert len(SH_LINES) >= 15
    for line in SH_LINES:
        argv = shlex.split(line)
        for prefix, extra in SMALL.items():
            if line.startswith(prefix):
                argv += extra
        r = subprocess.run([exe, *argv[1:]], cwd=tmp_path, env=_env(), capture_output=True,
                           text=True, timeout=1200)
        assert r.returncode == 0, (line, r.stderr[-2000:])
        assert "Traceback" not in r.stderr, line


def test_readme_quotes_the_committed_benchmarks():
    from benchmarks.readme import performance_lines

    for line in performance_lines():
        assert line in README, f"the README does not quote: {line}"


def test_no_path_outside_the_repository():
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = path.read_text()
        assert "/work/" not in text and "shared/" not in text and "REFERENCE.md" not in text, path


def test_every_relative_link_and_image_exists():
    """Every `[text](path)` and `![alt](path)` in the README and docs/ that is not a web
    address names a file of the repository."""
    missing = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)\s]+)\)", path.read_text()):
            if re.match(r"[a-z]+://|#|mailto:", target):
                continue
            if not (path.parent / target.split("#")[0]).exists():
                missing.append(f"{path.relative_to(ROOT)}: {target}")
    assert not missing, missing
    # the findings show the figures the study draws
    for fig in ("docs/fig4_step.png", "docs/fig5_swing_levels.png", "docs/fig11_slip.png"):
        assert f"]({fig})" in README, fig
