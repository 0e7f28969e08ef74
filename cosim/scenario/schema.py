"""Scenario schema: the top-level keys, the value checks and the one-line errors.

A scenario is one YAML mapping.  Unknown keys, wrong types, non-finite numbers and
out-of-range values are errors that name the file, the key path, the value and what is
allowed.  The sections ``plant``, ``camera``, ``controller`` and ``reference`` map their
keys to FMU parameters; the allowed names, ranges and choices come from the FMU's own
model description (ours, built from the shells' declarations, or one brought from
elsewhere with ``fmu:``), so there is one source of truth.  A parameter in radians may
also be given in degrees as ``<name>_deg``.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from pendulum3d.cosim.fmu_archive import Parameter
from pendulum3d.cosim.system import DOUBLE_PLANT_STATES, INSTANCES, PLANT_STATES
from pendulum3d.cosim.time_grid import whole_multiple

ANGLE_UNITS = ("rad", "rad/s", "rad/s2")
#: Results at no more than 10 ms spacing: the thesis's figures resolve the 8 ms frames.
MAX_OUTPUT_INTERVAL = 0.01
#: The scenarios shipped with the package (package data): ``cosim run circle_ramp`` finds
#: ``circle_ramp.yaml`` here when no such file is in the working folder.
SHIPPED_SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
#: The keys of a scenario file.
TOP_LEVEL = (
    "name",
    "description",
    "start_time",
    "stop_time",
    "step",
    "output_interval",
    "seed",
    "algorithm",
    "fall_limit_deg",
    "call_timeout",
    "metrics",
    "realtime",
    "system",
    *INSTANCES,
)
#: The keys of a scenario's ``realtime`` section (a run paced by the wall clock).
REALTIME_KEYS = ("factor", "strict")


class ScenarioError(ValueError):
    """Bad input in a scenario (or on the command line), reported as one line."""

    def __init__(self, source: str, key: str, value: Any, allowed: str):
        self.source, self.key, self.value, self.allowed = source, key, value, allowed
        shown = repr(value) if not isinstance(value, dict | list) else _short(value)
        key_shown = key if key.isprintable() else repr(key)  # one line, whatever the key
        if key == "file":  # the file itself, not one of its keys
            super().__init__(f"{source}: {allowed}")
        else:
            super().__init__(f"{source}: {key_shown}: {shown} is not allowed: {allowed}")

    def __reduce__(self):  # pickled by process pools and Dask with its own arguments
        return type(self), (self.source, self.key, self.value, self.allowed)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


@dataclass
class Component:
    """One instance of the system as the scenario configures it.

    Attributes
    ----------
    model_identifier : str
        Our FMU's model identifier, or the foreign FMU's.
    fmu : Path or None
        An FMU brought from elsewhere (``fmu:`` key), None for ours.
    start_values : dict
        FMU parameter name -> value (SI units), set before initialisation.
    period : float or None
        Communication period [s]; None for every master step.
    """

    model_identifier: str
    fmu: Path | None = None
    start_values: dict[str, Any] = field(default_factory=dict)
    period: float | None = None


@dataclass
class Scenario:
    """A validated scenario; all times in s, angles in rad."""

    source: str
    name: str
    description: str
    stop_time: float
    step: float
    output_interval: float
    seed: int
    algorithm: str
    fall_limit: float
    window_start: float | None
    controller_id: str
    controller_design: dict[str, Any]
    components: dict[str, Component]
    document: dict[str, Any]
    #: The ``system`` section (a SystemSection), None for the loop exactly as defined.
    system: Any = None
    #: Wall-clock limit of one FMI call [s] (``call_timeout``), None for none.
    call_timeout: float | None = None
    #: The first communication point [s] (``start_time``; only a system's may be other
    #: than 0).
    start_time: float = 0.0
    #: The ``realtime`` section: ``{"factor": float, "strict": int or None}``; None: the run
    #: is not paced.
    realtime: dict[str, Any] | None = None

    @property
    def problem(self) -> str:
        """``regulation`` or ``tracking``, from the reference kind."""
        if "reference" not in self.components:
            return "system"
        kind = self.components["reference"].start_values.get("kind", "ramp_circle")
        return "regulation" if kind == "regulation" else "tracking"

    @property
    def default_loop(self) -> bool:
        """Whether the scenario runs the loop of plant, camera, controller and reference."""
        return self.system is None or self.system.loop == "default"


# -- value checks ---------------------------------------------------------------------------
def is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def number(source: str, key: str, value: Any, minimum=None, maximum=None, positive=False):
    if not is_number(value):
        raise ScenarioError(source, key, value, "a number")
    if not math.isfinite(value):
        raise ScenarioError(source, key, value, "a finite number")
    if positive and value <= 0:
        raise ScenarioError(source, key, value, "a number > 0")
    if minimum is not None and value < minimum:
        raise ScenarioError(source, key, value, f"a number >= {minimum:g}")
    if maximum is not None and value > maximum:
        raise ScenarioError(source, key, value, f"a number <= {maximum:g}")
    return float(value)


def mapping(source: str, key: str, value: Any) -> dict:
    if not isinstance(value, dict):
        raise ScenarioError(source, key, value, "a mapping of keys to values")
    for name in value:
        if not isinstance(name, str):
            raise ScenarioError(source, f"{key}.{name}", name, "keys must be names (strings)")
    return value


def unknown_key(source: str, key: str, name: str, allowed) -> ScenarioError:
    allowed = sorted(allowed)
    close = difflib.get_close_matches(name, allowed, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    listing = ", ".join(allowed) if len(allowed) <= 12 else ", ".join(allowed[:12]) + ", ..."
    return ScenarioError(source, key, name, f"unknown key; {hint}allowed: {listing}")


def realtime_section(source: str, value: Any) -> dict[str, Any]:
    """The checked ``realtime`` section: ``factor`` (> 0, default 1) and ``strict`` (a whole
    number >= 1 of overruns in a row that stops the run, or None)."""
    section = mapping(source, "realtime", {} if value is None else value)
    for name in section:
        if name not in REALTIME_KEYS:
            raise unknown_key(source, f"realtime.{name}", name, REALTIME_KEYS)
    factor = number(source, "realtime.factor", section.get("factor", 1.0), positive=True)
    strict = section.get("strict")
    if strict is not None and (
        isinstance(strict, bool) or not isinstance(strict, int) or strict < 1
    ):
        raise ScenarioError(source, "realtime.strict", strict, "a whole number >= 1 (or no key)")
    return {"factor": float(factor), "strict": strict}


def multiple_of_step(source: str, key: str, value: float, step: float) -> None:
    if whole_multiple(value, step) is None:
        raise ScenarioError(source, key, value, f"a whole multiple of step = {step:g} s")


def parameter_value(source: str, key: str, parameter: Parameter, value: Any, degrees: bool):
    if parameter.kind == "String":
        if not isinstance(value, str):
            raise ScenarioError(source, key, value, "a string")
        if parameter.choices and value not in parameter.choices:
            raise ScenarioError(source, key, value, f"one of {', '.join(parameter.choices)}")
        return value
    if parameter.kind == "Boolean":
        if not isinstance(value, bool):
            raise ScenarioError(source, key, value, "true or false")
        return value
    if parameter.kind in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(source, key, value, "a whole number")
        return value
    scale = math.pi / 180.0 if degrees else 1.0
    si_value = number(source, key, value) * scale
    low, high = parameter.minimum, parameter.maximum
    unit = "deg" if degrees else parameter.unit
    if (low is not None and si_value < low) or (high is not None and si_value > high):
        shown_low = "-inf" if low is None else f"{low / scale:.6g}"
        shown_high = "inf" if high is None else f"{high / scale:.6g}"
        raise ScenarioError(
            source, key, value, f"a number in [{shown_low}, {shown_high}] {unit}".rstrip()
        )
    return si_value


def section_values(source: str, section: str, entries: dict, table: dict[str, Parameter]) -> dict:
    """Validate ``entries`` (key -> value) against ``table``; return FMU name -> SI value."""
    values: dict[str, Any] = {}
    allowed = set(table)
    allowed |= {f"{n}_deg" for n, p in table.items() if p.kind == "Real" and p.unit in ANGLE_UNITS}
    for name, value in entries.items():
        key = f"{section}.{name}"
        degrees = name.endswith("_deg") and name[:-4] in table
        parameter = table.get(name[:-4] if degrees else name)
        if parameter is None or (degrees and parameter.unit not in ANGLE_UNITS):
            raise unknown_key(source, key, name, allowed)
        fmu_name = parameter.name
        if fmu_name in values:
            raise ScenarioError(source, key, value, f"{fmu_name} is given twice")
        values[fmu_name] = parameter_value(source, key, parameter, value, degrees)
    return values


# -- loading ------------------------------------------------------------------------------------
def shipped_or_given(path: Path | str, shipped_folder: Path) -> Path:
    """``path``, or ``<shipped_folder>/<path>.yaml`` if ``path`` is a bare name of no file."""
    path = Path(path)
    shipped = shipped_folder / f"{path.name}.yaml"
    if not path.exists() and path.suffix == "" and path.name == str(path) and shipped.is_file():
        return shipped
    return path


def scenario_file(path: Path | str) -> Path:
    """``path``, or the shipped scenario of that name if there is no such file."""
    return shipped_or_given(path, SHIPPED_SCENARIOS)


def read_document(path: Path | str) -> dict:
    """Parse a scenario file into a mapping (ScenarioError if it is not YAML or no mapping).

    ``path`` may also name a shipped scenario (``circle_ramp``), see :func:`scenario_file`.
    """
    path = scenario_file(path)
    source = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(source, "file", source, "no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(source, "file", source, f"a readable text file ({error})") from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None) or "unreadable"
        raise ScenarioError(source, "file", text, f"not valid YAML{where}: {problem}") from None
    if not isinstance(document, dict):
        kind = "an empty file" if document is None else f"a {type(document).__name__}"
        raise ScenarioError(
            source, "file", document, f"a scenario is one YAML mapping of keys, not {kind}"
        )
    return document


def plant_initial(source: str, initial: dict, table: dict[str, Parameter]) -> dict:
    values = {}
    # the plant's states: the single pendulum's, or the double pendulum's when it has them
    states = [s for s in DOUBLE_PLANT_STATES if f"{s}_0" in table] or PLANT_STATES
    for name, value in initial.items():
        key = f"plant.initial.{name}"
        degrees = name.endswith("_deg")
        state = name[:-4] if degrees else name
        allowed = list(states) + [f"{s}_deg" for s in states if "psi" in s or "vartheta" in s]
        if state not in states or (degrees and name not in allowed):
            raise unknown_key(source, key, name, allowed)
        parameter = table.get(f"{state}_0")
        if parameter is None:
            raise ScenarioError(source, key, name, f"the plant FMU has no parameter {state}_0")
        if parameter.name in values:
            raise ScenarioError(source, key, value, f"{state} is given twice")
        values[parameter.name] = parameter_value(source, key, parameter, value, degrees)
    return values
