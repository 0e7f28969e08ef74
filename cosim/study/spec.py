"""Study files: the base scenario, the controllers, the grid and the random samples.

A study is one YAML mapping (the keys are a contract, see docs/studies.md)::

    scenario: ../scenarios/regulation.yaml  # relative to the study file or the working folder
    controllers: [pid, state_feedback]      # default: the base scenario's controller
    stop_time: 10.0                         # overrides the base scenario's
    vary:                                   # grid: the product of all lists
      camera.delay: [0.008, 0.016, 0.024]
      plant.M_B: {start: 0.08, stop: 0.12, step: 0.02}
    sample:                                 # random cases, combined with the grid
      n: 200
      seed: 1
      plant.l: {uniform: [0.35, 0.65]}
      plant.M_B: {normal: [0.1, 0.01]}
    metrics: [fell, max_abs_psi_deg]        # default: every number of metrics.json
    timeout_s: 60                           # per case (default from the stop time)

Every case is an ordinary scenario document: the base scenario with the case's values
set at their key paths (``plant.initial.psi_deg``, ``controller.design.R_diag``, ...),
its controller and stop time.  :func:`load_study` resolves every case through
:func:`pendulum3d.cosim.scenario.load_scenario` before anything runs, so a bad key or a
value out of an FMU's range is one error line naming the study file.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pendulum3d.cosim.scenario import Scenario, ScenarioError, load_scenario, read_document
from pendulum3d.cosim.scenario.overrides import with_controller
from pendulum3d.cosim.scenario.schema import (
    INSTANCES,
    is_number,
    mapping,
    number,
    scenario_file,
    shipped_or_given,
    unknown_key,
)
from pendulum3d.cosim.scenario.user_law import absolute_law, is_law

#: The keys of a study file.
STUDY_KEYS = (
    "name",
    "description",
    "scenario",
    "controllers",
    "stop_time",
    "vary",
    "sample",
    "metrics",
    "timeout_s",
)
#: The distributions of ``sample:`` and their two numbers.
DISTRIBUTIONS = {"uniform": "[low, high]", "normal": "[mean, standard deviation]"}
#: The numbers of metrics.json a study tabulates (its timings, ``wall_time_s`` and
#: ``realtime_factor``, are not results: the table's ``wall_time_s`` is the case's own).
METRICS = (
    "fell",
    "fall_time_s",
    "completed",
    "simulated_time_s",
    "steps",
    "max_abs_psi_deg",
    "max_abs_vartheta_deg",
    "max_abs_V_x",
    "max_abs_V_y",
    "rms_tracking_error_m",
    "window_start_s",
    "rms_psi_window_deg",
    "rms_vartheta_window_deg",
    "rms_tracking_error_window_m",
    "max_tracking_error_window_m",
    "max_cart_offset_window_m",
    "rms_psi_above_10Hz_window_deg",
    "rms_vartheta_above_10Hz_window_deg",
    "rms_cart_jerk_window_m_s3",
    "lost_steps",
    "rms_measurement_error_psi_deg",
    "rms_measurement_error_vartheta_deg",
)
#: Default per-case timeout: a fixed allowance plus this many wall seconds per simulated
#: second (a 20 s regulation run takes about 1.5 s; the default allows 70 s).
TIMEOUT_BASE_S = 30.0
TIMEOUT_PER_SIMULATED_S = 2.0
#: Digits kept of the values of a ``{start, stop, step}`` range (0.002 * 3 is 0.006).
RANGE_DIGITS = 12


@dataclass
class Case:
    """One run of a study.

    Attributes
    ----------
    id : str
        Hash of the resolved scenario document (16 hex digits).
    index : int
        Position in the study (the order of the final table).
    controller : str
    values : dict
        Key path -> value of every varied and sampled key, as in the study file.
    document : dict
        The scenario document the case runs (``cosim run`` on it gives the same numbers).
    scenario : Scenario
        ``document`` resolved by :func:`load_scenario`.
    """

    id: str
    index: int
    controller: str
    values: dict[str, Any]
    document: dict[str, Any]
    scenario: Scenario


@dataclass
class Study:
    """A validated study and all its cases."""

    source: str
    name: str
    description: str
    base: Path
    controllers: list[str]
    grid: dict[str, list]
    sampled: dict[str, tuple[str, float, float]]
    n_samples: int
    metrics: list[str]
    timeout_s: float
    cases: list[Case]
    document: dict[str, Any]

    @property
    def keys(self) -> list[str]:
        """The varied and then the sampled key paths, as named in the study file."""
        return [*self.grid, *self.sampled]


def load_study(
    study: Path | str | dict,
    fmu_dir: Path | str | None = None,
    base_dir: Path | None = None,
) -> Study:
    """Read a study, build its cases and resolve each through :func:`load_scenario`.

    Parameters
    ----------
    study : path or dict
        The study file (or a shipped study's name, ``delay_margin``), or its content.
    fmu_dir : path, optional
        Where our FMUs are built (default: as ``cosim run``).
    base_dir : path, optional
        Folder the paths of a dict study (its ``scenario:``, laws and ``fmu`` values) are
        relative to (default: the working folder).

    Raises
    ------
    ScenarioError
        On any bad input, naming the study file (or the base scenario), the key, the value
        and what is allowed.
    """
    if isinstance(study, dict):
        source, document, stem, folder = "<study>", study, "study", base_dir or Path(".")
    else:
        path = study_file(study)
        source, document, stem, folder = str(path), read_document(path), path.stem, path.parent
    for key in document:
        if key not in STUDY_KEYS:
            raise unknown_key(source, str(key), str(key), STUDY_KEYS)
    name = document.get("name", stem)
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise ScenarioError(source, "name", name, "a non-empty name without '/'")
    description = document.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(source, "description", description, "a string")
    base = _base_scenario(source, document, folder)
    base_document = _absolute_fmu_paths(read_document(base), base.parent)
    base_document.setdefault("name", base.stem)
    controllers = _controllers(source, document.get("controllers"))
    grid = {
        key: _grid_values(source, key, value)
        for key, value in mapping(source, "vary", document.get("vary") or {}).items()
    }
    n_samples, seed, sampled = _sample_spec(source, document.get("sample"), grid)
    metrics = _metric_names(source, document.get("metrics"))
    stop_time = None
    if "stop_time" in document:
        stop_time = number(source, "stop_time", document["stop_time"], positive=True)
    timeout = document.get("timeout_s")
    if timeout is not None:
        timeout = number(source, "timeout_s", timeout, positive=True)

    places = {key: f"vary.{key}" for key in grid} | {key: f"sample.{key}" for key in sampled}
    points = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())]
    draws = _draw(sampled, n_samples, seed) if sampled else [{}]
    cases: list[Case] = []
    seen: dict[str, int] = {}
    for point in points:
        for draw in draws:
            for controller in controllers:
                values = {**point, **draw}
                case_document = _case_document(
                    source, base_document, values, places, controller, stop_time, folder
                )
                scenario = _resolve(
                    source,
                    base,
                    {"document": case_document, "values": values, "stop_time": stop_time},
                    places,
                    fmu_dir,
                )
                case_id = case_hash(case_document)
                if case_id in seen:
                    raise ScenarioError(
                        source, "vary", values, f"distinct cases (case {seen[case_id]} is the same)"
                    )
                seen[case_id] = len(cases)
                label = scenario.controller_id  # a law's: its class name
                cases.append(Case(case_id, len(cases), label, values, case_document, scenario))
    if timeout is None:
        longest = max(case.scenario.stop_time for case in cases)
        timeout = TIMEOUT_BASE_S + TIMEOUT_PER_SIMULATED_S * longest
    return Study(
        source=source,
        name=name,
        description=description,
        base=base,
        controllers=list(dict.fromkeys(case.controller for case in cases)),
        grid=grid,
        sampled=sampled,
        n_samples=n_samples,
        metrics=metrics,
        timeout_s=timeout,
        cases=cases,
        document=document,
    )


#: The studies shipped with the package: ``cosim sweep delay_margin`` finds them here.
SHIPPED_STUDIES = Path(__file__).resolve().parents[2] / "studies"


def study_file(path: Path | str) -> Path:
    """``path``, or the shipped study of that name if there is no such file."""
    return shipped_or_given(path, SHIPPED_STUDIES)


def case_hash(document: dict) -> str:
    """The id of a case: SHA-256 of its scenario document as canonical JSON (16 hex digits)."""
    text = json.dumps(document, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _base_scenario(source: str, document: dict, folder: Path) -> Path:
    """The base scenario: relative to the study file, else the working folder, else shipped."""
    value = document.get("scenario")
    if not isinstance(value, str) or not value:
        raise ScenarioError(source, "scenario", value, "required: the path of the base scenario")
    for candidate in (folder / value, Path(value)):  # an absolute value is both
        if candidate.is_file():
            return candidate
    return scenario_file(value)  # a shipped scenario's name, or "no such file" when read


def _absolute_fmu_paths(document: dict, folder: Path) -> dict:
    """``<section>.fmu`` made absolute against ``folder`` (as ``cosim run`` reads them)."""
    for instance in INSTANCES:
        section = document.get(instance)
        if isinstance(section, dict) and isinstance(section.get("fmu"), str):
            path = Path(section["fmu"])
            section["fmu"] = str(path if path.is_absolute() else (folder / path).resolve())
    section = document.get("controller")
    if isinstance(section, dict) and is_law(section.get("law")):
        section["law"] = absolute_law(section["law"], folder)
    return document


def _controllers(source: str, value: Any) -> list[str | None]:
    """The study's ``controllers``; without, ``[None]``: the base scenario's controller
    section as it stands (load_scenario names its errors, as ``cosim run`` would)."""
    from pendulum3d.controllers.registry import CONTROLLERS

    if value is None:
        return [None]
    if not isinstance(value, list) or not value:
        raise ScenarioError(source, "controllers", value, "a non-empty list of controller ids")
    for name in value:
        if name not in CONTROLLERS and not is_law(name):
            raise ScenarioError(
                source, "controllers", name,
                f"one of {', '.join(CONTROLLERS)}, or a law file.py:Class",
            )  # fmt: skip
    if len(set(value)) != len(value):
        raise ScenarioError(source, "controllers", value, "each controller once")
    return list(value)


def _grid_values(source: str, key: str, value: Any) -> list:
    where = f"vary.{key}"
    if isinstance(value, list):
        if not value:
            raise ScenarioError(source, where, value, "a non-empty list of values")
        return value
    if not isinstance(value, dict) or set(value) != {"start", "stop", "step"}:
        raise ScenarioError(source, where, value, "a list of values or {start, stop, step}")
    start = number(source, f"{where}.start", value["start"])
    stop = number(source, f"{where}.stop", value["stop"])
    step = number(source, f"{where}.step", value["step"], positive=True)
    count = (stop - start) / step
    if count < 0 or abs(count - round(count)) > 1e-9 * max(1.0, count):
        raise ScenarioError(
            source, f"{where}.stop", value["stop"], f"start + a whole number of steps ({step:g})"
        )
    return [float(f"{start + k * step:.{RANGE_DIGITS}g}") for k in range(round(count) + 1)]


def _sample_spec(source: str, value: Any, grid: dict) -> tuple[int, int, dict]:
    if value is None:
        return 0, 0, {}
    section = dict(mapping(source, "sample", value))
    n = section.pop("n", None)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ScenarioError(source, "sample.n", n, "required: a whole number of cases >= 1")
    seed = section.pop("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(source, "sample.seed", seed, "a whole number >= 0")
    if not section:
        raise ScenarioError(source, "sample", value, "at least one key path to draw")
    sampled = {}
    for key, spec in section.items():
        where = f"sample.{key}"
        if key in grid:
            raise ScenarioError(source, where, spec, f"a key not also in vary ({key})")
        if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
            allowed = " or ".join(f"{{{d}: {a}}}" for d, a in DISTRIBUTIONS.items())
            raise ScenarioError(source, where, spec, allowed)
        [(kind, pair)] = spec.items()
        if not isinstance(pair, list) or len(pair) != 2 or not all(map(is_number, pair)):
            raise ScenarioError(
                source, f"{where}.{kind}", pair, f"two numbers {DISTRIBUTIONS[kind]}"
            )
        first, second = (number(source, f"{where}.{kind}", x) for x in pair)
        if (kind == "uniform" and second <= first) or (kind == "normal" and second <= 0):
            allowed = "low < high" if kind == "uniform" else "a standard deviation > 0"
            raise ScenarioError(source, f"{where}.{kind}", pair, allowed)
        sampled[key] = (kind, first, second)
    return n, seed, sampled


def _draw(sampled: dict, n: int, seed: int) -> list[dict]:
    """``n`` random cases, drawn case by case (the first ``k`` do not depend on ``n``)."""
    generator = np.random.default_rng(seed)
    draw = {"uniform": generator.uniform, "normal": generator.normal}
    return [
        {key: float(draw[kind](first, second)) for key, (kind, first, second) in sampled.items()}
        for _ in range(n)
    ]


def _metric_names(source: str, value: Any) -> list[str]:
    if value is None:
        return list(METRICS)
    if not isinstance(value, list) or not value:
        raise ScenarioError(source, "metrics", value, "a non-empty list of metrics.json names")
    for name in value:
        if name not in METRICS:
            raise unknown_key(source, "metrics", str(name), METRICS)
    return list(value)


def set_path(document: dict, key: str, value: Any) -> None:
    """Set ``document[a][b][c] = value`` for the key path ``a.b.c`` (mappings made as needed)."""
    *parents, last = key.split(".")
    node = document
    for i, part in enumerate(parents):
        child = node.setdefault(part, {})
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise KeyError(".".join(parents[: i + 1]))
        node = child
    node[last] = value


def _case_document(
    source: str,
    base: dict,
    values: dict,
    places: dict[str, str],
    controller: str | None,
    stop_time: float | None,
    folder: Path,
) -> dict:
    document = copy.deepcopy(base)
    for key, value in values.items():
        try:
            set_path(document, key, value)
        except KeyError as error:
            raise ScenarioError(
                source, places[key], value, f"a key path into mappings ({error.args[0]} is none)"
            ) from None
    if controller is not None:
        section = document.get("controller")
        section = section if isinstance(section, dict) else {}
        document["controller"] = with_controller(section, controller, folder)
    if stop_time is not None:
        document["stop_time"] = stop_time
    return _absolute_fmu_paths(document, folder)


def _resolve(
    source: str,
    base: Path,
    case: dict,
    places: dict[str, str],
    fmu_dir: Path | str | None,
) -> Scenario:
    """``load_scenario`` of a case; its errors name the study's key or the base scenario.

    ``case`` holds the case's ``document``, its ``values`` and whether the study set the
    ``stop_time``.
    """
    try:
        return load_scenario(case["document"], fmu_dir=fmu_dir)
    except ScenarioError as error:
        for key, value in case["values"].items():
            if (
                error.key == key
                or error.key.startswith(f"{key}.")
                or key.startswith(f"{error.key}.")
            ):  # the value of this key path (or a key inside it) is not allowed
                raise ScenarioError(source, places[key], value, error.allowed) from None
        if error.key == "stop_time" and case["stop_time"]:
            raise ScenarioError(source, "stop_time", error.value, error.allowed) from None
        raise ScenarioError(str(base), error.key, error.value, error.allowed) from None
