"""Compatibility: the model files moved to :mod:`mechanisms.model_file`.

``from leg_models.model_file import load_model`` keeps working; new code imports from
:mod:`mechanisms.model_file`.
"""

from __future__ import annotations

from mechanisms.model_file import (
    SCHEMA,
    load_builder,
    load_model,
    parse_model_text,
    read_model_file,
)

__all__ = ["load_model", "read_model_file", "parse_model_text", "load_builder", "SCHEMA"]
