"""The example model files shipped with bondleg (TOML, see docs/model-files.md).

``list_examples()`` maps each example's name to its file; ``load_example(name)``
reads it into a :class:`~mechanisms.mechanism.Mechanism`.
"""

from __future__ import annotations

import difflib
from pathlib import Path

from bondgraph.errors import ModelError

__all__ = ["list_examples", "example_path", "load_example", "EXAMPLES"]

_DIR = Path(__file__).resolve().parent

#: name -> file name, in the order `bondleg models` lists them
EXAMPLES = {
    "fourbar": "fourbar.toml",
    "slider-crank": "slider_crank.toml",
    "jansen": "jansen.toml",
    "linkage-leg-file": "linkage_leg.toml",
    "slip-runner": "slip_runner.toml",
    "compass-walker": "compass_walker.toml",
    "linkage-leg-hop": "linkage_leg_hop.toml",
}


def list_examples() -> dict:
    """``{name: path}`` of every shipped example model file."""
    return {name: _DIR / f for name, f in EXAMPLES.items()}


def example_path(name: str) -> Path:
    """The path of an example's model file."""
    if name not in EXAMPLES:
        close = difflib.get_close_matches(name, list(EXAMPLES), n=2)
        hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
        raise ModelError(f"no example model {name!r}{hint}; examples: {', '.join(EXAMPLES)}")
    return _DIR / EXAMPLES[name]


def load_example(name: str):
    """The :class:`~mechanisms.mechanism.Mechanism` of an example."""
    from mechanisms.model_file import read_model_file

    return read_model_file(example_path(name))
