"""Scenario files: strict loading and validation (DESIGN.md section 5).

A scenario is one YAML mapping.  Unknown keys, wrong types, non-finite numbers and
out-of-range values are errors that name the file, the key path, the value and what is
allowed.  The sections ``plant``, ``camera``, ``reference`` and ``controller`` map their
keys to FMU parameters; the allowed names, ranges and choices come from the FMU shells'
own declarations (or, for an FMU brought from elsewhere with ``fmu:``, from its model
description), so there is one source of truth.  A parameter in radians may also be given
in degrees as ``<name>_deg``.
"""

from __future__ import annotations

import difflib
import importlib
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from controllers.registry import CONTROLLERS
from cosim.build import fmu_specs
from cosim.slave import variable_kind
from cosim.system import interface_of

INSTANCES = ("plant", "camera", "reference", "controller")
#: Model identifier of our FMU for each instance (the controller's comes from its id).
DEFAULT_MODELS = {"plant": "Pendulum3D", "camera": "Camera", "reference": "Reference"}
ALGORITHMS = ("gauss-seidel", "jacobi")
PLANT_STATES = ("psi", "psi_dot", "x", "x_dot", "vartheta", "vartheta_dot", "y", "y_dot")
ANGLE_UNITS = ("rad", "rad/s", "rad/s2")
#: Plant parameters the camera needs too (table inclinations for the calibration pattern,
#: its own inclinations, the rod length for the angles); copied unless the camera sets them.
SHARED_WITH_CAMERA = ("alpha", "beta", "theta", "gamma", "l")
MAX_OUTPUT_INTERVAL = 0.01  # DESIGN.md section 5: results at no more than 10 ms spacing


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


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


@dataclass(frozen=True)
class Parameter:
    """What an FMU parameter accepts."""

    name: str
    kind: str  # "Real", "Integer", "Boolean" or "String"
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    default: Any = None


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
    """

    model_identifier: str
    fmu: Path | None = None
    start_values: dict[str, Any] = field(default_factory=dict)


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

    @property
    def problem(self) -> str:
        """``regulation`` or ``tracking``, from the reference kind."""
        kind = self.components["reference"].start_values.get("kind", "ramp_circle")
        return "regulation" if kind == "regulation" else "tracking"


# -- parameter tables -------------------------------------------------------------------------
_TABLE_CACHE: dict[str, dict[str, Parameter]] = {}


def parameter_table(model_identifier: str) -> dict[str, Parameter]:
    """Parameters of our FMU ``model_identifier`` from its shell's declarations."""
    if model_identifier not in _TABLE_CACHE:
        spec = fmu_specs()[model_identifier]
        module = importlib.import_module(spec.script.removesuffix(".py").replace("/", "."))
        slave = getattr(module, model_identifier)
        _TABLE_CACHE[model_identifier] = {
            v.name: Parameter(
                v.name,
                variable_kind(v).__name__,  # "Real", "String" or "Boolean"
                v.unit,
                v.minimum,
                v.maximum,
                tuple(v.choices),
                v.start,
            )
            for v in slave.variables
            if v.causality == "parameter"
        }
    return _TABLE_CACHE[model_identifier]


def foreign_fmu_table(path: Path, source: str, key: str) -> tuple[str, dict[str, Parameter]]:
    """Model identifier and parameters of an FMU from elsewhere, checked before use."""
    import fmpy

    if not path.is_file():
        raise ScenarioError(source, key, str(path), "no such file")
    if not zipfile.is_zipfile(path):
        raise ScenarioError(source, key, str(path), "not an FMU (not a zip archive)")
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        if "modelDescription.xml" not in names:
            raise ScenarioError(source, key, str(path), "not an FMU (no modelDescription.xml)")
        target = Path("/fmu-root")
        for member in names:
            resolved = (target / member).resolve()
            if member.startswith("/") or target not in (resolved, *resolved.parents):
                raise ScenarioError(
                    source, key, str(path), f"unsafe archive member {member!r} escapes the FMU"
                )
    try:
        description = fmpy.read_model_description(str(path), validate=False)
    except Exception as error:  # noqa: BLE001 - any parse failure is the file's fault
        first_line = str(error).strip().splitlines()[0] if str(error).strip() else type(error)
        raise ScenarioError(
            source, key, str(path), f"malformed modelDescription.xml ({first_line})"
        ) from None
    if description.coSimulation is None:
        raise ScenarioError(source, key, str(path), "an FMI 2.0 co-simulation FMU")
    instance = key.split(".", 1)[0]
    declared = {v.name: (v.causality, v.type) for v in description.modelVariables}
    for variable, causality in interface_of(instance).items():
        if declared.get(variable) != (causality, "Real"):
            raise ScenarioError(
                source,
                key,
                str(path),
                f"an FMU with a Real {causality} {variable!r} (the {instance} interface of "
                f"DESIGN.md section 3: {', '.join(sorted(interface_of(instance)))})",
            )
    table = {
        v.name: Parameter(
            v.name,
            v.type,
            v.unit or "",
            _number_or_none(v.min),
            _number_or_none(v.max),
            default=_number_or_none(v.start) if v.type == "Real" else v.start,
        )
        for v in description.modelVariables
        if v.causality == "parameter"
    }
    return description.coSimulation.modelIdentifier, table


def _default(component: Component, name: str):
    """Default value of parameter ``name`` of our FMU (None for foreign FMUs)."""
    if component.fmu is not None:
        return None
    parameter = parameter_table(component.model_identifier).get(name)
    return None if parameter is None else parameter.default


def _number_or_none(value) -> float | None:
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


# -- value checks ---------------------------------------------------------------------------
def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _number(source: str, key: str, value: Any, minimum=None, maximum=None, positive=False):
    if not _is_number(value):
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


def _mapping(source: str, key: str, value: Any) -> dict:
    if not isinstance(value, dict):
        raise ScenarioError(source, key, value, "a mapping of keys to values")
    for name in value:
        if not isinstance(name, str):
            raise ScenarioError(source, f"{key}.{name}", name, "keys must be names (strings)")
    return value


def _unknown(source: str, key: str, name: str, allowed) -> ScenarioError:
    allowed = sorted(allowed)
    close = difflib.get_close_matches(name, allowed, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    listing = ", ".join(allowed) if len(allowed) <= 12 else ", ".join(allowed[:12]) + ", ..."
    return ScenarioError(source, key, name, f"unknown key; {hint}allowed: {listing}")


def _multiple_of_step(source: str, key: str, value: float, step: float) -> None:
    ratio = value / step
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
        raise ScenarioError(source, key, value, f"a whole multiple of step = {step:g} s")


def _parameter_value(source: str, key: str, parameter: Parameter, value: Any, degrees: bool):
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
    number = _number(source, key, value) * scale
    low, high = parameter.minimum, parameter.maximum
    unit = "deg" if degrees else parameter.unit
    if (low is not None and number < low) or (high is not None and number > high):
        shown_low = "-inf" if low is None else f"{low / scale:.6g}"
        shown_high = "inf" if high is None else f"{high / scale:.6g}"
        raise ScenarioError(
            source, key, value, f"a number in [{shown_low}, {shown_high}] {unit}".rstrip()
        )
    return number


def _parameters(source: str, section: str, entries: dict, table: dict[str, Parameter]) -> dict:
    """Validate ``entries`` (key -> value) against ``table``; return FMU name -> SI value."""
    values: dict[str, Any] = {}
    allowed = set(table)
    allowed |= {f"{n}_deg" for n, p in table.items() if p.kind == "Real" and p.unit in ANGLE_UNITS}
    for name, value in entries.items():
        key = f"{section}.{name}"
        degrees = name.endswith("_deg") and name[:-4] in table
        parameter = table.get(name[:-4] if degrees else name)
        if parameter is None or (degrees and parameter.unit not in ANGLE_UNITS):
            raise _unknown(source, key, name, allowed)
        fmu_name = parameter.name
        if fmu_name in values:
            raise ScenarioError(source, key, value, f"{fmu_name} is given twice")
        values[fmu_name] = _parameter_value(source, key, parameter, value, degrees)
    return values


# -- loading ------------------------------------------------------------------------------------
TOP_LEVEL = (
    "name",
    "description",
    "stop_time",
    "step",
    "output_interval",
    "seed",
    "algorithm",
    "fall_limit_deg",
    "metrics",
    *INSTANCES,
)


def read_document(path: Path | str) -> dict:
    """Parse a scenario file into a mapping (ScenarioError if it is not YAML or no mapping)."""
    path = Path(path)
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


def load_scenario(
    scenario: Path | str | dict,
    *,
    controller: str | None = None,
    stop_time: float | None = None,
    algorithm: str | None = None,
) -> Scenario:
    """Read and validate a scenario; apply the command-line overrides.

    Parameters
    ----------
    scenario : path or dict
        A YAML file, or its content as a dict (source shown as ``<scenario>``).
    controller, stop_time, algorithm : optional
        Overrides of ``controller.name``, ``stop_time`` and ``algorithm``.

    Raises
    ------
    ScenarioError
        On any bad input, naming the file, the key, the value and what is allowed.
    """
    if isinstance(scenario, dict):
        source, document, stem = "<scenario>", scenario, "scenario"
    else:
        source, document, stem = str(scenario), read_document(scenario), Path(scenario).stem
    for key in document:
        if key not in TOP_LEVEL:
            raise _unknown(source, str(key), str(key), TOP_LEVEL)
    document = dict(document)
    if stop_time is not None:
        _number("command line", "--stop-time", stop_time, positive=True)
        document["stop_time"] = stop_time
    if algorithm is not None:
        if algorithm not in ALGORITHMS:
            raise ScenarioError("command line", "--algorithm", algorithm, " or ".join(ALGORITHMS))
        document["algorithm"] = algorithm

    scenario_name = document.get("name", stem)
    if (
        not isinstance(scenario_name, str)
        or not scenario_name
        or "/" in scenario_name
        or scenario_name.startswith(".")
    ):
        raise ScenarioError(source, "name", scenario_name, "a non-empty name without '/'")
    description = document.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(source, "description", description, "a string")
    if "stop_time" not in document:
        raise ScenarioError(source, "stop_time", None, "required: the simulated time in s")
    stop = _number(source, "stop_time", document["stop_time"], positive=True)
    step = _number(source, "step", document.get("step", 0.001), positive=True)
    if step > stop:
        raise ScenarioError(source, "step", step, f"a step <= stop_time = {stop:g} s")
    _multiple_of_step(source, "stop_time", stop, step)
    interval = _number(
        source,
        "output_interval",
        document.get("output_interval", 0.01),
        positive=True,
        maximum=MAX_OUTPUT_INTERVAL,
    )
    _multiple_of_step(source, "output_interval", interval, step)
    seed = document.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(source, "seed", seed, "a whole number >= 0")
    chosen_algorithm = document.get("algorithm", "gauss-seidel")
    if chosen_algorithm not in ALGORITHMS:
        raise ScenarioError(source, "algorithm", chosen_algorithm, " or ".join(ALGORITHMS))
    fall_limit_deg = _number(
        source, "fall_limit_deg", document.get("fall_limit_deg", 30.0), positive=True, maximum=90.0
    )
    metrics = _mapping(source, "metrics", document.get("metrics", {}) or {})
    window_start = None
    for key, value in metrics.items():
        if key != "window_start":
            raise _unknown(source, f"metrics.{key}", key, ["window_start"])
        window_start = _number(source, "metrics.window_start", value, minimum=0.0, maximum=stop)

    components: dict[str, Component] = {}
    sections = {}
    for instance in INSTANCES:
        section = document.get(instance, {})
        sections[instance] = dict(_mapping(source, instance, {} if section is None else section))

    controller_section = sections["controller"]
    controller_id = controller if controller is not None else controller_section.pop("name", None)
    controller_section.pop("name", None)
    where = (
        ("command line", "--controller") if controller is not None else (source, "controller.name")
    )
    if not isinstance(controller_id, str) or controller_id not in CONTROLLERS:
        raise ScenarioError(*where, controller_id, f"one of {', '.join(CONTROLLERS)}")
    design = _mapping(source, "controller.design", controller_section.pop("design", {}) or {})
    controller_design, designed_gains = _designed_gains(source, controller_id, design)

    for instance in INSTANCES:
        section = sections[instance]
        model = (
            CONTROLLERS[controller_id].model_identifier
            if instance == "controller"
            else DEFAULT_MODELS[instance]
        )
        fmu = None
        if "fmu" in section:
            fmu_value = section.pop("fmu")
            if not isinstance(fmu_value, str):
                raise ScenarioError(source, f"{instance}.fmu", fmu_value, "a path to an .fmu file")
            fmu = Path(fmu_value)
            if not fmu.is_absolute() and source != "<scenario>":
                fmu = Path(source).parent / fmu
            model, table = foreign_fmu_table(fmu, source, f"{instance}.fmu")
        else:
            table = parameter_table(model)
        initial = {}
        if instance == "plant" and "initial" in section:
            initial = _plant_initial(
                source, _mapping(source, "plant.initial", section.pop("initial")), table
            )
        values = _parameters(source, instance, section, table)
        for name, value in initial.items():
            if name in values:
                raise ScenarioError(
                    source, f"plant.{name}", values[name], "also set in plant.initial"
                )
            values[name] = value
        if instance == "controller" and designed_gains:
            missing = sorted(set(designed_gains) - set(table))
            if missing:
                raise ScenarioError(
                    source, "controller.design", design,
                    f"an FMU with the designed parameters ({missing[0]} is missing)",
                )  # fmt: skip
            values = {**designed_gains, **values}  # parameters given explicitly win
        if "seed" in table and "seed" not in values:
            values["seed"] = float(seed) if table["seed"].kind == "Real" else seed
        components[instance] = Component(model, fmu, values)

    camera = components["camera"]
    if camera.fmu is None:  # one physical value each: the camera sees the plant's table and rod
        for parameter in SHARED_WITH_CAMERA:
            plant_value = components["plant"].start_values.get(parameter)
            if plant_value is not None and parameter not in camera.start_values:
                camera.start_values[parameter] = plant_value

    period = camera.start_values.get("period", _default(camera, "period"))
    if period is not None:
        _multiple_of_step(source, "camera.period", period, step)

    resolved = dict(document)
    resolved.update(
        name=scenario_name,
        stop_time=stop,
        step=step,
        output_interval=interval,
        seed=seed,
        algorithm=chosen_algorithm,
        fall_limit_deg=fall_limit_deg,
    )
    resolved["controller"] = {"name": controller_id, **dict(document.get("controller") or {})}
    resolved["controller"]["name"] = controller_id
    return Scenario(
        source=source,
        name=scenario_name,
        description=description,
        stop_time=stop,
        step=step,
        output_interval=interval,
        seed=seed,
        algorithm=chosen_algorithm,
        fall_limit=math.radians(fall_limit_deg),
        window_start=window_start,
        controller_id=controller_id,
        controller_design=controller_design,
        components=components,
        document=resolved,
    )


def _plant_initial(source: str, initial: dict, table: dict[str, Parameter]) -> dict:
    values = {}
    for name, value in initial.items():
        key = f"plant.initial.{name}"
        degrees = name.endswith("_deg")
        state = name[:-4] if degrees else name
        allowed = list(PLANT_STATES) + [
            f"{s}_deg" for s in PLANT_STATES if "psi" in s or "vartheta" in s
        ]
        if state not in PLANT_STATES or (degrees and name not in allowed):
            raise _unknown(source, key, name, allowed)
        parameter = table.get(f"{state}_0")
        if parameter is None:
            raise ScenarioError(source, key, name, f"the plant FMU has no parameter {state}_0")
        if parameter.name in values:
            raise ScenarioError(source, key, value, f"{state} is given twice")
        values[parameter.name] = _parameter_value(source, key, parameter, value, degrees)
    return values


def _is_numeric_default(value: Any) -> bool:
    if _is_number(value):
        return True
    try:
        return len(value) > 0 and all(_is_number(v) for v in value)
    except TypeError:
        return False


def _designed_gains(source: str, controller_id: str, design: dict) -> tuple[dict, dict]:
    """Check ``controller.design`` and run the design with it.

    The options are the numeric keyword arguments of ``design_<id>`` (weights, rates,
    omega); the design itself runs here, so that options it rejects (a weight vector of the
    wrong length, weights without a stabilising solution) are bad input, not a failure in
    the middle of a run.

    Returns
    -------
    options : dict
        The checked options.
    gains : dict
        FMU parameter name -> designed value (``K[1,1]`` ...), to set on the controller.
    """
    if not design:
        return {}, {}
    import inspect

    from controllers.common import flatten_parameters

    info = CONTROLLERS[controller_id]
    module = importlib.import_module(f"controllers.{info.module}")
    function = getattr(module, f"design_{info.id}")
    options = [
        p.name
        for p in inspect.signature(function).parameters.values()
        if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and _is_numeric_default(p.default)
    ]
    checked = {}
    for name, value in design.items():
        key = f"controller.design.{name}"
        if name not in options:
            raise _unknown(source, key, name, options)
        if _is_number(value):
            checked[name] = _number(source, key, value)
        elif isinstance(value, list) and value and all(_is_number(v) for v in value):
            checked[name] = [_number(source, f"{key}[{i}]", v) for i, v in enumerate(value)]
        else:
            raise ScenarioError(source, key, value, "a number or a list of numbers")
    try:
        gains = flatten_parameters(function(**checked))
    except Exception as error:  # noqa: BLE001 - any rejection by the design is bad input
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error)
        raise ScenarioError(
            source, "controller.design", design, f"options the {info.id} design accepts ({reason})"
        ) from None
    bad = sorted(name for name, value in gains.items() if not math.isfinite(value))
    if bad:
        raise ScenarioError(
            source, "controller.design", design, f"a design with finite gains ({bad[0]} is not)"
        )
    return checked, gains
