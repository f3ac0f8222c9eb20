"""Independent reference models used by the tests (no bond-graph code)."""
