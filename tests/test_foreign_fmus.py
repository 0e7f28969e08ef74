"""FMUs written against the FMI standard, not for this loop (tests/c_fmus: CDecay,
CCounter, CTypes, CTable, CBall; FMI 2.0 and 3.0), run as their authors meant them:
start times other than 0, steps of 0.1 to 1 s, a requested end, every type of value
(String included), a file from resources/, events inside a step.  Each runs through a
scenario and through an SSP under both algorithms and is compared with FMPy's
``simulate_fmu`` at the same step and output interval."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pytest
import yaml
from fmpy import simulate_fmu

from pendulum3d.cosim.cli import main
from pendulum3d.cosim.fmi import FmuError, UnsupportedFmuError, check_supported
from pendulum3d.cosim.fmu_archive import read_description
from pendulum3d.cosim.master import InstanceSpec, Master
from pendulum3d.cosim.results import read_mat
from pendulum3d.cosim.watchdog import EXIT_TIMEOUT

from .c_fmus.build import MODELS, cached
from .test_stuck_fmus import stuck_native  # noqa: F401 - the native stuck FMU (a fixture)

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")

ALGORITHMS = ("gauss-seidel", "jacobi")
ROUTES = ("scenario", "ssp")
#: The suite: each model at the DefaultExperiment it declares (start, stop, step).
SUITE = {name: MODELS[name].experiment for name in ("CDecay", "CCounter", "CTypes", "CTable",
                                                    "CBall")}  # fmt: skip
#: Models whose outputs depend on the step size's last bit (exp(-k h), the parabola of
#: the ball): FMPy steps by the differences of its grid points (t0 + (n + 1) h) - (t0 + n h),
#: which are not h to the last bit for h = 0.1; the master passes h itself.  At a step
#: that is a binary fraction (0.125 s) the calls are the same and so are the numbers.
STEP_SENSITIVE = {"CDecay": 1e-15, "CBall": 1e-14}


@pytest.fixture(scope="module")
def c_fmus():
    """The C test FMUs, compiled once per version of their sources: model identifier ->
    FMU path."""
    return cached()


def _identifier(model: str, version: str) -> str:
    return model if version == "2.0" else f"{model}3"


def _scenario(folder: Path, instances: dict, connections=(), **settings) -> Path:
    """A scenario file of a system without the loop: instance -> (FMU, start values)."""
    document = {
        "name": "suite",
        **settings,
        "system": {
            "loop": "none",
            "instances": {
                name: {"fmu": str(fmu), **({"start": start} if start else {})}
                for name, (fmu, start) in instances.items()
            },
            "connections": [{"source": s, "target": t} for s, t in connections],
        },
    }
    path = folder / "suite.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


_SSV_TYPES = {bool: "Boolean", int: "Integer", float: "Real", str: "String"}


def _ssp(folder: Path, instances: dict, connections=(), *, start=0.0, stop=1.0, step=0.001) -> Path:
    """An SSP 1.0 archive of the system, the FMUs inside it, its DefaultExperiment and
    OSP FixedStepAlgorithm as given."""
    components = []
    for name, (fmu, values) in instances.items():
        parameters = "".join(
            f'<ssv:Parameter name="{key}"><ssv:{_SSV_TYPES[type(value)]} '
            f"value={quoteattr(str(value).lower() if isinstance(value, bool) else str(value))}"
            "/></ssv:Parameter>"
            for key, value in (values or {}).items()
        )
        bindings = (
            "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
            f"<ssv:ParameterSet version='1.0' name='{name}'><ssv:Parameters>{parameters}"
            "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
            "</ssd:ParameterBindings>"
            if parameters
            else ""
        )
        components.append(
            f'<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
            f'source="resources/{Path(fmu).name}">{bindings}</ssd:Component>'
        )
    links = "".join(
        '<ssd:Connection startElement="{}" startConnector="{}" endElement="{}" '
        'endConnector="{}"/>'.format(*source.split("."), *target.split("."))
        for source, target in connections
    )
    ssd = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="suite"
  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
  xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
  <ssd:System name="suite">
    <ssd:Elements>{"".join(components)}</ssd:Elements>
    <ssd:Connections>{links}</ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="{start!r}" stopTime="{stop!r}">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
      <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm>
    </ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""
    path = folder / "suite.ssp"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("SystemStructure.ssd", ssd)
        for fmu, _ in instances.values():
            archive.write(fmu, f"resources/{Path(fmu).name}")
    return path


def _run(folder: Path, route: str, instances: dict, connections=(), *, start, stop, step,
         algorithm="gauss-seidel", interval=None, options=()) -> tuple[int, Path]:  # fmt: skip
    """``cosim run`` of the system through ``route``: its exit code and results folder."""
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / "out"
    if route == "scenario":
        settings = {"start_time": start, "stop_time": stop, "step": step, "algorithm": algorithm}
        if interval is not None:
            settings["output_interval"] = interval
        path = _scenario(folder, instances, connections, **settings)
        argv = ["run", str(path), "--out", str(out), *options]
    else:
        path = _ssp(folder, instances, connections, start=start, stop=stop, step=step)
        argv = ["run", str(path), "--out", str(out), "--algorithm", algorithm, *options]
        if interval is not None:
            argv += ["--output-interval", str(interval)]
    return main(argv), out


def _metrics(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


def largest_difference_to_fmpy(fmu: Path, out: Path, instance: str, start, stop, step) -> float:
    """The largest difference between our results.mat and FMPy's ``simulate_fmu`` of
    ``fmu`` at the same step and output interval, over every numeric output and the time
    (same rows required)."""
    theirs = simulate_fmu(
        str(fmu), start_time=start, stop_time=stop, output_interval=step, fmi_type="CoSimulation"
    )
    ours = read_mat(out / "results.mat")
    assert len(ours["time"]) == len(theirs), "rows differ"
    names = [n for n in theirs.dtype.names if n != "time" and theirs[n].dtype.kind in "fiub"]
    assert names, "no numeric output to compare"
    differences = [np.max(np.abs(ours["time"] - theirs["time"]))]
    for name in names:
        differences.append(
            np.max(np.abs(ours[f"{instance}.{name}"] - np.asarray(theirs[name], dtype=float)))
        )
    return float(max(differences))


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model", list(SUITE))
def test_suite_runs_as_fmpy_runs_it(c_fmus, tmp_path, model, version, route, algorithm):
    """Each FMU at its own DefaultExperiment (start 0.5 s, steps 0.1, 0.2, 1 s): the rows
    of FMPy at the same instants, the numbers to the last bit where the calls are the same
    (CDecay and CBall depend on the step's last bit, below)."""
    fmu = c_fmus[_identifier(model, version)]
    start, stop, step = SUITE[model]
    code, out = _run(
        tmp_path, route, {"m": (fmu, None)}, start=start, stop=stop, step=step,
        algorithm=algorithm,
    )  # fmt: skip
    assert code == 0
    difference = largest_difference_to_fmpy(fmu, out, "m", start, stop, step)
    assert difference <= STEP_SENSITIVE.get(model, 0.0)
    time = read_mat(out / "results.mat")["time"]
    assert time[0] == start and time[-1] == pytest.approx(stop if model != "CCounter" else 1.0)


@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("model", list(STEP_SENSITIVE))
def test_the_same_calls_give_fmpys_numbers_to_the_last_bit(c_fmus, tmp_path, model, route):
    """At a step that is a binary fraction FMPy's steps equal ours: every bit the same."""
    for version in ("2.0", "3.0"):
        fmu = c_fmus[_identifier(model, version)]
        code, out = _run(tmp_path / version, route, {"m": (fmu, None)}, start=0.5, stop=3.0,
                         step=0.125)  # fmt: skip
        assert code == 0
        assert largest_difference_to_fmpy(fmu, out, "m", 0.5, 3.0, 0.125) == 0.0


@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize(("start", "stop"), [(0.5, 3.0), (1e-5, 3.00001), (-1.0, 2.0)])
def test_start_times_are_honoured(c_fmus, tmp_path, route, start, stop):
    """The first row at the start, the last at the stop, and the FMU's own clock (the
    start time it was given, then its steps) equal to the recorded time."""
    code, out = _run(tmp_path, route, {"d": (c_fmus["CDecay"], {"k": 2.0})},
                     start=start, stop=stop, step=0.01)  # fmt: skip
    assert code == 0
    columns = read_mat(out / "results.mat")
    assert columns["time"][0] == start
    assert columns["time"][-1] == pytest.approx(stop, abs=1e-12)
    assert len(columns["time"]) == round((stop - start) / 0.01) + 1
    np.testing.assert_allclose(columns["d.clock"], columns["time"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(columns["d.x"], np.exp(-2.0 * (columns["time"] - start)), rtol=1e-12)
    assert _metrics(out)["simulated_time_s"] == pytest.approx(stop - start)


def test_an_ssp_starting_after_0_runs_to_its_stop_time(c_fmus, tmp_path, capsys):
    """startTime 0.5, stopTime 3, step 0.01: 2.5 s simulated, the last row at 3.0."""
    code, out = _run(tmp_path, "ssp", {"b": (c_fmus["CBall"], None)}, start=0.5, stop=3.0,
                     step=0.01)  # fmt: skip
    assert code == 0
    assert "2.500 s simulated" in capsys.readouterr().out
    assert read_mat(out / "results.mat")["time"][-1] == 3.0


@pytest.mark.parametrize("route", ROUTES)
def test_times_off_the_step_grid_are_bad_input_naming_both(c_fmus, tmp_path, route, capsys):
    code, _ = _run(tmp_path, route, {"d": (c_fmus["CDecay"], None)}, start=0.5, stop=3.05,
                   step=0.1)  # fmt: skip
    assert code == 2
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and "Traceback" not in error
    assert "0.5" in error and "3.05" in error and "0.1" in error


@pytest.mark.parametrize(
    ("route", "step", "interval", "rows"),
    [
        ("scenario", 0.1, None, 31),  # default: the step when it is longer than 10 ms
        ("scenario", 0.1, 0.5, 7),
        ("ssp", 0.1, None, 31),
        ("ssp", 0.1, 0.3, 11),  # 0 ... 2.7 and the stop, 3.0
        ("ssp", 0.01, None, 301),  # default 10 ms
        ("ssp", 0.01, 0.1, 31),
    ],
)
def test_steps_and_output_intervals_of_any_size(c_fmus, tmp_path, route, step, interval, rows):
    """``--output-interval`` and ``output_interval`` are honoured, longer than 10 ms too;
    the stop time is always the last row."""
    code, out = _run(tmp_path, route, {"b": (c_fmus["CBall3"], None)}, start=0.0, stop=3.0,
                     step=step, interval=interval)  # fmt: skip
    assert code == 0
    time = read_mat(out / "results.mat")["time"]
    assert len(time) == rows and time[-1] == pytest.approx(3.0)
    spacing = interval or max(step, 0.01)
    np.testing.assert_allclose(np.diff(time[:-1]), spacing, rtol=1e-9)


def test_output_interval_not_a_multiple_of_the_step_is_bad_input(c_fmus, tmp_path, capsys):
    code, _ = _run(tmp_path, "ssp", {"b": (c_fmus["CBall"], None)}, start=0.0, stop=3.0,
                   step=0.1, interval=0.25)  # fmt: skip
    assert code == 2
    assert "--output-interval: 0.25 is not allowed: a whole multiple" in capsys.readouterr().err


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_a_requested_end_is_a_result(c_fmus, tmp_path, version, route, algorithm, capsys):
    """The counter asks to end after its 5th step (t = 1 s at 0.2 s): exit 0, the row of
    that instant recorded for every instance (the decay completes the step), the reason
    and the FMI call named for its version."""
    counter = c_fmus[_identifier("CCounter", version)]
    code, out = _run(
        tmp_path, route, {"counter": (counter, None), "d": (c_fmus["CDecay3"], None)},
        start=0.0, stop=2.0, step=0.2, algorithm=algorithm,
    )  # fmt: skip
    assert code == 0
    metrics = _metrics(out)
    assert metrics["stop_reason"] == "fmu_terminated" and metrics["completed"] is True
    message = metrics["stop_message"]
    assert message.startswith("counter asked to end the simulation at t = 1 s")
    call = "fmi2DoStep returned fmi2Discard with fmi2Terminated" if version == "2.0" else (
        "fmi3DoStep set terminateSimulation")  # fmt: skip
    assert call in message and "fmi3OK" not in message
    assert metrics["simulated_time_s"] == pytest.approx(1.0)
    columns = read_mat(out / "results.mat")
    np.testing.assert_allclose(columns["time"], np.arange(6) * 0.2, rtol=0, atol=1e-12)
    assert columns["counter.count"].tolist() == [0, 1, 2, 3, 4, 5]
    np.testing.assert_allclose(columns["d.x"], np.exp(-columns["time"]), rtol=1e-12)
    assert "note: counter asked to end" in capsys.readouterr().err


def test_a_requested_end_in_the_pendulum_loop_keeps_its_metrics(c_fmus, fmu_dir, tmp_path):
    """An added instance that asks to end stops the loop as a result: its metrics too."""
    from .conftest import SCENARIOS

    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document.update(stop_time=1.0)
    document["camera"]["mode"] = "geometric"
    document["system"] = {
        "instances": {"counter": {"fmu": str(c_fmus["CCounter3"]), "start": {"limit": 250}}}
    }
    path = tmp_path / "counted.yaml"
    path.write_text(yaml.safe_dump(document))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-plot"]) == 0
    metrics = _metrics(tmp_path / "out")
    assert metrics["stop_reason"] == "fmu_terminated" and metrics["fell"] is False
    assert metrics["simulated_time_s"] == pytest.approx(0.25)
    assert metrics["max_abs_psi_deg"] > 0.0
    rows = list(csv.reader(open(tmp_path / "out" / "results.csv")))  # noqa: SIM115
    assert float(rows[-1][0]) == pytest.approx(0.25)


# -- a get that fails names the instant of the values it could not give ----------------------
#: CUnreadable's outputs (value reference, FMI 2.0 and FMI 3.0 get).
UNREADABLE = {"y": (0, "fmi2GetReal", "fmi3GetFloat64"),
              "ticks": (1, "fmi2GetInteger", "fmi3GetInt32"),
              "label": (4, "fmi2GetString", "fmi3GetString")}  # fmt: skip


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("period", [None, 0.2], ids=["fast", "sampled"])
@pytest.mark.parametrize("output", UNREADABLE)
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_a_get_that_fails_names_the_instant_of_its_values(c_fmus, version, output, period,
                                                          algorithm):  # fmt: skip
    """The clock's output cannot be read from t = 0.5 s on: the run stops at the get after
    the step to 0.6 s, whether the instance is fast (read after its step from 0.4 s) or
    sampled (its values of 0.6 s published at 0.6 s), its Real, Integer or String output
    (the Real one read as connected to the caller); the rows up to 0.4 s are kept."""
    reference, *calls = UNREADABLE[output]
    clock = c_fmus[_identifier("CUnreadable", version)]
    start = {"refused": reference, "from": 0.5}

    def run():
        return Master(
            [InstanceSpec("clock", clock, start, period)], [], 0.2 if period is None else 0.1,
            algorithm, output_interval=0.2, external=["clock.y"],
        ).run(1.0)  # fmt: skip

    result = run()
    call = calls[version == "3.0"]
    status = "fmi2Error" if version == "2.0" else "fmi3Error"
    assert result.stop.kind == "fmu_error"
    assert result.stop.time == pytest.approx(0.6, abs=1e-12)
    assert result.stop.message == (
        f"clock: {call} returned {status} at t = 0.6 s: value reference {reference} cannot "
        "be read at t = 0.6 s"
    )
    np.testing.assert_allclose(result.columns["time"], [0.0, 0.2, 0.4], rtol=0, atol=1e-12)
    assert result.columns["clock.ticks"].tolist() == [0, 1, 2]
    assert result.columns["clock.label"].tolist() == ["tick 0", "tick 1", "tick 2"]

    start["from"] = 0.0  # at the first read, after initialisation: an error, no run
    with pytest.raises(FmuError, match=f"^clock: {call} returned {status} at t = 0 s$"):
        run()


# -- refusals: the real reason and the FMU's path ------------------------------------------
_FMI3_HEAD = (
    '<?xml version="1.0" encoding="UTF-8"?><fmiModelDescription fmiVersion="3.0" '
    'modelName="X" instantiationToken="{0}">'
)
_REFUSED = {
    "FMI 1.0": (
        '<?xml version="1.0" encoding="UTF-8"?><fmiModelDescription fmiVersion="1.0" '
        'modelName="X" modelIdentifier="X" guid="{0}" numberOfContinuousStates="0" '
        'numberOfEventIndicators="0"><ModelVariables/></fmiModelDescription>',
        r"FMI 1\.0 \(supported: FMI 2\.0 and 3\.0 co-simulation\)",
    ),
    "model exchange": (
        _FMI3_HEAD + '<ModelExchange modelIdentifier="X"/><ModelVariables>'
        '<Float64 name="time" valueReference="0" causality="independent"/></ModelVariables>'
        "<ModelStructure/></fmiModelDescription>",
        r"no co-simulation interface \(model exchange only\)",
    ),
    "scheduled execution": (
        _FMI3_HEAD + '<ScheduledExecution modelIdentifier="X"/><ModelVariables>'
        '<Float64 name="time" valueReference="0" causality="independent"/></ModelVariables>'
        "<ModelStructure/></fmiModelDescription>",
        r"no co-simulation interface \(scheduled execution only\)",
    ),
    "array": (
        _FMI3_HEAD + '<CoSimulation modelIdentifier="X"/><ModelVariables>'
        '<Float64 name="time" valueReference="0" causality="independent"/>'
        '<Float64 name="y" valueReference="1" causality="output"><Dimension start="3"/>'
        '</Float64></ModelVariables><ModelStructure><Output valueReference="1"/>'
        "</ModelStructure></fmiModelDescription>",
        r"output 'y' is an array \(FMI 3\.0 arrays are not supported\)",
    ),
    "Binary": (
        _FMI3_HEAD + '<CoSimulation modelIdentifier="X"/><ModelVariables>'
        '<Float64 name="time" valueReference="0" causality="independent"/>'
        '<Binary name="b" valueReference="1" causality="input"/></ModelVariables>'
        "<ModelStructure/></fmiModelDescription>",
        r"input 'b' is a Binary \(FMI 3\.0 Binary is not supported\)",
    ),
    "clock": (
        _FMI3_HEAD + '<CoSimulation modelIdentifier="X"/><ModelVariables>'
        '<Float64 name="time" valueReference="0" causality="independent"/>'
        '<Clock name="c" valueReference="1" causality="input" intervalVariability="triggered"/>'
        "</ModelVariables><ModelStructure/></fmiModelDescription>",
        r"input 'c' is a Clock \(FMI 3\.0 clocks are not supported\)",
    ),
}


def _refused_fmu(folder: Path, reason: str) -> Path:
    path = folder / f"{reason.replace(' ', '_')}.fmu"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("modelDescription.xml", _REFUSED[reason][0].format("{0-1-2-3-4}"))
    return path


@pytest.mark.parametrize("reason", list(_REFUSED))
def test_each_refusal_names_the_reason_and_the_fmus_path(tmp_path, reason, capsys):
    """The message form: ``<path>: <reason>``, from the check, a scenario and an SSP."""
    import re

    path = _refused_fmu(tmp_path, reason)
    pattern = _REFUSED[reason][1]
    with pytest.raises(UnsupportedFmuError, match=rf"^{re.escape(str(path))}: {pattern}$"):
        check_supported(read_description(path), path)
    for route in ROUTES:
        code, _ = _run(tmp_path / route, route, {"x": (path, None)}, start=0.0, stop=1.0,
                       step=0.1)  # fmt: skip
        error = capsys.readouterr().err.strip()
        assert code == 2 and error.count("\n") == 0, error
        shown = str(path) if route == "scenario" else f"suite.ssp:resources/{path.name}"
        assert re.search(rf"{re.escape(shown)}: {pattern}", error), error


# -- strings, fmu.log -----------------------------------------------------------------------
@pytest.mark.parametrize("route", ROUTES)
def test_string_outputs_are_kept_in_csv_and_mat(c_fmus, tmp_path, route):
    text = 'a "quoted", comma'
    code, out = _run(
        tmp_path, route,
        {"two": (c_fmus["CTypes"], {"u_string": text}), "three": (c_fmus["CTypes3"], None)},
        start=0.0, stop=2.0, step=1.0,
    )  # fmt: skip
    assert code == 0
    with open(out / "results.csv", newline="") as file:
        rows = list(csv.DictReader(file))
    assert [row["two.y_string"] for row in rows] == [text] * 3
    assert [row["three.y_string"] for row in rows] == ["start"] * 3
    assert f'"{text.replace(chr(34), 2 * chr(34))}"' in (out / "results.csv").read_text()
    columns = read_mat(out / "results.mat")
    assert list(columns["two.y_string"]) == [text] * 3
    assert list(columns["three.y_string"]) == ["start"] * 3
    import h5py

    with h5py.File(out / "results.mat") as mat:
        assert mat["two/y_string"].attrs["MATLAB_class"] == b"char"
        assert mat["two/y_string"].shape == (len(text), 3)


def test_the_loops_streamed_files_name_the_strings_they_leave_out(c_fmus, fmu_dir, tmp_path,
                                                                 capsys):  # fmt: skip
    from .conftest import SCENARIOS

    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document.update(stop_time=0.05)
    document["camera"]["mode"] = "geometric"
    document["system"] = {"instances": {"types": {"fmu": str(c_fmus["CTypes3"])}}}
    path = tmp_path / "typed.yaml"
    path.write_text(yaml.safe_dump(document))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-plot"]) == 0
    line = "String outputs not recorded here: types.y_string"
    assert line in capsys.readouterr().err
    assert line in (out / "fmu.log").read_text()
    assert "types.y_int64" in (out / "results.csv").read_text().splitlines()[0]


@pytest.mark.parametrize("route", ROUTES)
def test_fmu_log_is_written_when_no_fmu_logs(c_fmus, tmp_path, route):
    code, out = _run(tmp_path, route, {"d": (c_fmus["CDecay"], None)}, start=0.0, stop=1.0,
                     step=0.1)  # fmt: skip
    assert code == 0 and (out / "fmu.log").read_text() == ""


# -- typed connections between FMI 2.0 and 3.0: the receiving FMU got the value -------------
#: Sender values, unlike every start value of the receiver.
_SENT = {"u_real": -3.5, "u_integer": 41, "u_boolean": False, "u_enumeration": 3,
         "u_string": "sent across"}  # fmt: skip
_FMI3_NAMES = {"real": "float64", "integer": "int32"}


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("direction", ["2.0 -> 3.0", "3.0 -> 2.0"])
def test_typed_connections_reach_the_receiving_fmu(c_fmus, tmp_path, direction, route, algorithm):
    """Real, Integer (Int32), Boolean, Enumeration and String from one FMU version to the
    other: the receiver's feedthrough outputs equal the sender's values."""
    sender_version = direction.split(" ")[0]
    two_to_three = sender_version == "2.0"

    def name(kind: str, version: str, prefix: str) -> str:
        return f"{prefix}_{_FMI3_NAMES.get(kind, kind) if version == '3.0' else kind}"

    receiver_version = "3.0" if two_to_three else "2.0"
    kinds = [k[2:] for k in _SENT]
    start = {name(k, sender_version, "u"): _SENT[f"u_{k}"] for k in kinds}
    connections = [
        (f"sender.{name(k, sender_version, 'y')}", f"receiver.{name(k, receiver_version, 'u')}")
        for k in kinds
    ]
    instances = {
        "sender": (c_fmus["CTypes" if two_to_three else "CTypes3"], start),
        "receiver": (c_fmus["CTypes3" if two_to_three else "CTypes"], None),
    }
    code, out = _run(tmp_path, route, instances, connections, start=0.0, stop=3.0, step=1.0,
                     algorithm=algorithm)  # fmt: skip
    assert code == 0
    columns = read_mat(out / "results.mat")
    # the sender's outputs hold the sent values from initialisation on: both algorithms
    # pass them in the step from 0 (the receiver's first row shows its own start values)
    first = 1
    for kind in kinds:
        received = columns[f"receiver.{name(kind, receiver_version, 'y')}"][first:]
        sent = _SENT[f"u_{kind}"]
        expected = [float(sent) if not isinstance(sent, str) else sent] * len(received)
        assert list(received) == expected, kind


# -- every option of `cosim run FILE.ssp` is honoured ---------------------------------------
def _chain_ssp(c_fmus, folder: Path) -> Path:
    """sine -> gain -> integrator: Jacobi differs from Gauss-Seidel."""
    return _ssp(
        folder,
        {"source": (c_fmus["CSine"], {"omega": 2.0}), "gain": (c_fmus["CGain3"], {"k": 3.0}),
         "integral": (c_fmus["CIntegrator"], None)},
        [("source.y", "gain.u"), ("gain.y", "integral.u")], stop=1.0, step=0.01,
    )  # fmt: skip


def test_ssp_options_stop_time_algorithm_out(c_fmus, tmp_path):
    path = _chain_ssp(c_fmus, tmp_path)
    runs = {}
    for algorithm in ALGORITHMS:
        out = tmp_path / algorithm
        argv = ["run", str(path), "--out", str(out), "--algorithm", algorithm, "--stop-time", "0.5"]
        assert main(argv) == 0
        runs[algorithm] = read_mat(out / "results.mat")
        assert _metrics(out)["algorithm"] == algorithm
        assert yaml.safe_load((out / "scenario.yaml").read_text())["stop_time"] == 0.5
    assert runs["jacobi"]["time"][-1] == 0.5
    difference = np.abs(runs["jacobi"]["integral.y"] - runs["gauss-seidel"]["integral.y"])
    assert difference.max() > 1e-3


def test_ssp_options_progress_profile_and_refused_controller(c_fmus, tmp_path, capsys):
    path = _chain_ssp(c_fmus, tmp_path)
    assert main(["run", str(path), "--out", str(tmp_path / "a"), "--progress", "--profile"]) == 0
    captured = capsys.readouterr()
    assert "suite: t = 1.00 / 1 s" in captured.err
    assert "µs per macro step: source" in captured.out
    assert main(["run", str(path), "--out", str(tmp_path / "b"), "--no-plot"]) == 0
    assert not list((tmp_path / "b").glob("*.png"))
    assert main(["run", str(path), "--controller", "pid"]) == 2
    assert "--controller: not for an SSP file" in capsys.readouterr().err
    assert main(["run", str(path), "--call-timeout", "-1"]) == 2


def test_ssp_option_call_timeout_ends_a_stuck_run_with_its_results(request, tmp_path):
    """A native FMU stuck from t = 0.5 s: --call-timeout ends the run, the rows kept."""
    stuck = request.getfixturevalue("stuck_native")
    path = _ssp(tmp_path, {"stuck": (stuck, None)}, stop=1000.0, step=0.01)
    out = tmp_path / "out"
    process = subprocess.run(
        [sys.executable, "-m", "pendulum3d.cosim", "run", str(path), "--out", str(out),
         "--call-timeout", "1"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert process.returncode == EXIT_TIMEOUT, process.stderr
    metrics = _metrics(out)
    assert metrics["stop_reason"] == "fmu_timeout"
    assert read_mat(out / "results.mat")["time"][-1] == pytest.approx(0.5)


def test_a_requested_end_survives_a_process_pool():
    import pickle

    from pendulum3d.cosim.fmi import FmuTerminated

    ended = pickle.loads(pickle.dumps(FmuTerminated("counter", "3.0", 1.0)))
    assert (ended.instance, ended.version, ended.time) == ("counter", "3.0", 1.0)
    assert str(ended) == (
        "counter asked to end the simulation at t = 1 s (fmi3DoStep set terminateSimulation)"
    )


def test_output_interval_option_is_refused_for_a_scenario_file(c_fmus, tmp_path, capsys):
    path = _scenario(tmp_path, {"d": (c_fmus["CDecay"], None)}, stop_time=1.0, step=0.1)
    assert main(["run", str(path), "--output-interval", "0.2"]) == 2
    assert "--output-interval: only for an SSP file" in capsys.readouterr().err


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_sampled_instances_string_is_the_one_it_published(c_fmus, tmp_path, algorithm):
    """The counter, sampled every 2 s, publishes its label ("count <n>") of the step
    before at each due step: recorded and passed on is that String, not the counter's
    buffer after its next step (the String is copied out of the FMU when read)."""
    document = {
        "name": "sampled",
        "stop_time": 4.0,
        "step": 1.0,
        "algorithm": algorithm,
        "system": {
            "loop": "none",
            "instances": {
                "counter": {"fmu": str(c_fmus["CCounter3"]), "period": 2.0,
                            "start": {"limit": 0}},
                "receiver": {"fmu": str(c_fmus["CTypes"])},
            },
            "connections": [{"source": "counter.label", "target": "receiver.u_string"}],
        },
    }  # fmt: skip
    from pendulum3d.cosim.run import run_scenario

    result = run_scenario(document, write=False)
    assert list(result.columns["counter.label"]) == [
        "count 0", "count 0", "count 1", "count 1", "count 2"
    ]  # fmt: skip
    assert list(result.columns["receiver.y_string"]) == [
        "start", "count 0", "count 0", "count 1", "count 1"
    ]  # fmt: skip
