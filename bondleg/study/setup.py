"""Setting up the study: what it runs on, how its finished parts are stored and reused.

- :class:`StudyConfig`: the cases (shipped case numbers or parameter files),
  phases, tolerances and switches.
- :func:`resolve_cases`: each case as a :class:`Case` (label, parameters).
- :class:`Parts`: finished parts stored atomically under ``out/.parts``, each
  keyed by a hash of EVERY input that changes a result (the configuration, the
  case's parameter values, the model's source and the library versions). A part
  whose key differs, or that is unreadable or malformed, is computed again.
- :class:`Progress`: progress bars (tqdm) and status lines on stderr.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bondgraph.errors import ModelError
from bondgraph.files import atomic_write

from ..progress import Progress  # noqa: F401 - the study's progress, re-exported

__all__ = ["StudyConfig", "Case", "resolve_cases", "Parts", "Progress", "STUDY_VERSION",
           "ANALYSED_LEVELS", "TEST_STATES", "atomic_write", "json_default"]

STUDY_VERSION = 4
#: the levels step 2 analyses per phase (the paper's: swing 4 and 5, stance 6)
ANALYSED_LEVELS = {"swing": (4, 5), "stance": (6,)}
#: th1 and th2 - th2_rest: the same differences as (th1, th2)
TEST_STATES = ("thigh_theta", "q_knee")
PHASES = ("swing", "stance")


@dataclass(frozen=True)
class StudyConfig:
    """What to study and how.

    Attributes
    ----------
    cases : tuple of str
        Shipped cases (``"1"``, ``"case2"``) or Linkage Leg parameter files.
    phases : tuple of str
    out : str
        Output directory.
    r : float
        Step-2 stage cut-off.
    stages : int
        Stages kept by the reduced graphs.
    dt : float
        The common time grid of step 1 (cost J on ``t = k dt``).
    rtol, atol : float
        Integrator tolerances of the sweep.
    signed : bool
        Step 2 on signed energies instead of absolute.
    analyse : {"all", "elements"}
        Step 2 on every bond, or only on the bonds of one-port elements.
    reduced : bool
        Build, compile and simulate the reduced graphs (of the focus case).
    sensitivity : bool
        Re-check the step-1 and equivalence claims with perturbed parameters (focus case).
    focus : str or None
        The case the figures, reduced graphs and sensitivity use (default: case 3
        when studied, else the first case).
    html : bool
        Also write ``report.html``, the study as one self-contained web page.
    """

    cases: tuple = ("1", "2", "3")
    phases: tuple = PHASES
    out: str = "results"
    r: float = 1.5
    stages: int = 3
    dt: float = 1e-3
    rtol: float = 1e-8
    atol: float = 1e-10
    signed: bool = False
    reduced: bool = True
    sensitivity: bool = True
    analyse: str = "all"
    focus: str | None = None
    html: bool = False

    def check(self) -> None:
        """Clear errors for a configuration that cannot run (before anything is computed)."""
        if not self.cases:
            raise ModelError("`--cases`: the case list is empty; give case numbers (1,2,3) or "
                             "parameter files")
        if not self.phases:
            raise ModelError("`--phases`: the phase list is empty; use swing, stance or both")
        for ph in self.phases:
            if ph not in PHASES:
                raise ModelError(f"`--phases`: {ph!r} is not a phase; use swing, stance")
        if len(set(self.phases)) != len(self.phases):
            raise ModelError("`--phases`: a phase is given twice")
        if not (math.isfinite(self.r) and self.r > 1):
            raise ModelError(f"`--r {self.r}`: the stage cut-off must be a number above 1")
        if self.stages < 1:
            raise ModelError(f"`--stages {self.stages}`: keep at least one stage")
        if self.analyse not in ("all", "elements"):
            raise ModelError(f"`analyse` must be 'all' or 'elements', got {self.analyse!r}")
        for name in ("dt", "rtol", "atol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ModelError(f"`{name}` must be a positive finite number, got {v!r}")


@dataclass(frozen=True)
class Case:
    """One parameter set the study runs on: its label (for every report and figure) and values."""

    label: str
    ref: str
    lp: object  # leg_models.parameters.LegParameters
    pset: object  # bondgraph.model.ParameterSet

    def values_key(self) -> str:
        """A hash of every parameter value of the case (a changed file changes it)."""
        d = {f.name: getattr(self.lp, f.name) for f in dataclasses.fields(self.lp)
             if f.name not in ("provenance", "path", "name")}
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=repr).encode()).hexdigest()


def resolve_cases(cfg: StudyConfig) -> list:
    """Every case of `cfg` as a :class:`Case`; labels are the case names or file stems."""
    from bondleg import leg

    cases, seen = [], set()
    for ref in cfg.cases:
        ref = str(ref).strip()
        try:
            pset = leg.leg_model().parameter_set(ref)
        except ModelError as err:
            raise ModelError(f"`--cases`: {ref!r}: {err}") from None
        label = pset.name
        if label in seen:
            label = f"{label}_{len(cases) + 1}"
        seen.add(label)
        cases.append(Case(label, ref, pset.data, pset))
    return cases


def focus_case(cfg: StudyConfig, cases: list):
    """The case the figures, reduced graphs and sensitivity use."""
    if cfg.focus is not None:
        for c in cases:
            if cfg.focus in (c.label, c.ref):
                return c
        raise ModelError(f"`focus` {cfg.focus!r} is not one of the cases "
                         f"{', '.join(c.label for c in cases)}")
    for c in cases:
        if c.label == "case3":
            return c
    return cases[0]


# ------------------------------------------------------------------------------ files
def json_default(o):
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def finite(x):
    """A float, or None for a missing or non-finite value (JSON has no inf or NaN)."""
    return None if x is None or not math.isfinite(x) else float(x)


class Parts:
    """Finished parts of a study under ``out/.parts``, each keyed by every input it depends on.

    Parameters
    ----------
    out : Path
    base : dict
        The inputs every part depends on (configuration, model source, versions).
    """

    def __init__(self, out: Path, base: dict):
        self.dir = out / ".parts"
        self.base = base
        self.reused: list = []
        self.computed: list = []
        self.rejected: list = []

    def key(self, name: str, inputs: dict) -> str:
        payload = {"part": name, "base": self.base, "inputs": inputs}
        return hashlib.sha256(json.dumps(payload, sort_keys=True, default=repr).encode()).hexdigest()

    def get(self, name: str, inputs: dict, fn, valid=None):
        """The part `name`: reused if stored under the same key and valid, else ``fn()``.

        Parameters
        ----------
        inputs : dict
            What this part depends on beyond the base (case values, removed elements, ...).
        valid : callable (value) -> bool, optional
            A check of a stored value's shape; a failing part is computed again.
        """
        key = self.key(name, inputs)
        path = self.dir / f"{name}.json"
        if path.exists():
            status, value = self._load(path, key)
            if status == "ok" and (valid is None or _safe_valid(valid, value)):
                self.reused.append(name)
                return value
            if status != "stale":
                self.rejected.append(name)  # corrupt or malformed: computed again
        value = fn()
        text = json.dumps({"key": key, "value": value}, default=json_default)
        if path.is_dir():
            shutil.rmtree(path)
        atomic_write(path, text)
        self.computed.append(name)
        return json.loads(text)["value"]

    @staticmethod
    def _load(path: Path, key: str):
        """``("ok", value)``, ``("stale", None)`` (another key) or ``("corrupt", None)``."""
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError, RecursionError):
            return "corrupt", None
        if not isinstance(data, dict) or "key" not in data:
            return "corrupt", None
        if data["key"] != key:
            return "stale", None
        if data.get("value") is None:
            return "corrupt", None
        return "ok", data["value"]


def _safe_valid(valid, value) -> bool:
    try:
        return bool(valid(value))
    except (KeyError, TypeError, IndexError, AttributeError, ValueError):
        return False
