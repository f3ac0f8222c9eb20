"""Every command that runs a model has the same run flags: one definition, the same help,
defaults, choices and types (bondleg.commands._common.add_run_arguments)."""

from __future__ import annotations

import argparse

import pytest

from bondleg.cli import build_parser
from bondleg.commands._common import METHODS, RUN_FLAGS


def _actions(sub: str) -> dict:
    parser = build_parser()
    sp = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    p = sp.choices[sub]
    return {s: a for a in p._actions for s in a.option_strings}


def _describe(a):
    return (a.dest, a.help, a.default, a.choices, a.type, a.metavar, type(a).__name__)


@pytest.mark.parametrize("sub", ["sweep", "animate"])
def test_commands_share_the_run_flags(sub):
    ref, other = _actions("simulate"), _actions(sub)
    for flag in RUN_FLAGS:
        assert flag in other, f"`bondleg {sub}` lacks {flag}"
        assert _describe(other[flag]) == _describe(ref[flag]), flag


def test_every_method_on_every_command():
    for sub in ("simulate", "sweep"):
        assert tuple(_actions(sub)["--method"].choices) == METHODS == (
            "dopri5", "radau5", "rosenbrock23")


def test_no_leg_flags_among_the_generic_ones():
    acts = _actions("simulate")
    assert "--hip" not in acts and "--case" not in acts
