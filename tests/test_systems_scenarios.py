"""Systems in scenario files and SSP archives: the system section, the C controller in
regulation.yaml, the filtered camera, SSP export and import, OSP libcosim on C FMUs."""

from __future__ import annotations

import csv
import math
import re
import shutil
import zipfile

import numpy as np
import pytest

from pendulum3d.cosim.cli import main
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import ScenarioError, load_scenario, read_document
from pendulum3d.cosim.ssp import export_ssp
from pendulum3d.cosim.ssp_import import load_ssp

from .c_fmus.build import build_all
from .conftest import SCENARIOS

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")
PLANT = ("plant.psi", "plant.vartheta", "plant.x", "plant.y")


@pytest.fixture(scope="module")
def c_fmus(tmp_path_factory):
    if shutil.which("cc") is None:
        pytest.skip("needs a C compiler (cc)")
    return build_all(tmp_path_factory.mktemp("c-fmus"))


def _read_csv(path) -> dict[str, np.ndarray]:
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    values = np.array(rows[1:], dtype=float)
    return {name: values[:, j] for j, name in enumerate(rows[0])}


def _regulation(**changes) -> dict:
    document = read_document(SCENARIOS / "regulation.yaml")
    document.update(changes)
    return document


#: The plant's true angles to the controller instead of the camera's: no pixel quantiser in
#: the loop, so two implementations of one law whose arithmetic differs in its last bits
#: stay within those bits (through the camera, a last-bit change may move one frame's
#: detection by a subpixel step, and the trajectories part from there).
TRUE_ANGLES = {
    "connections": [
        {"source": "plant.psi", "target": "controller.psi"},
        {"source": "plant.vartheta", "target": "controller.vartheta"},
    ]
}


@needs_cc
def test_c_controller_balances_the_pendulum_like_the_python_one(c_fmus, fmu_dir):
    """CStateFeedback.fmu (C, reads K and L as parameters) in regulation.yaml's loop: with
    the true angles the same trajectories as StateFeedback.fmu to 1e-9 over the 20 s; with
    the camera, balanced as well."""
    runs = {}
    for system in (TRUE_ANGLES, None):
        for controller in ("python", "c"):
            document = _regulation() if system is None else _regulation(system=system)
            if controller == "c":
                document["controller"] = {
                    "name": "state_feedback",
                    "fmu": str(c_fmus["CStateFeedback"]),
                }
            runs[system is None, controller] = run_scenario(document, write=False)
    python, c = runs[False, "python"], runs[False, "c"]
    assert c.fmus["controller"] == "CStateFeedback (CStateFeedback.fmu)"
    assert python.fmus["controller"] == "StateFeedback (StateFeedback.fmu)"
    for column in (*PLANT, "controller.V_x", "controller.V_y"):
        np.testing.assert_allclose(c.columns[column], python.columns[column], rtol=0, atol=1e-9)
    for run in runs.values():
        assert run.stop is None
        assert max(abs(run.columns["plant.psi"][-100:])) < math.radians(0.1)  # balanced


def test_filtered_camera_runs_the_low_pass_between_camera_and_controller(fmu_dir):
    """The filter's output is the exact ZOH low-pass of the camera's psi (scipy) and is
    what the controller acts on."""
    from scipy.signal import lfilter

    document = read_document(SCENARIOS / "filtered_camera.yaml")
    document.update(stop_time=0.5, output_interval=0.001)
    result = run_scenario(document, write=False)
    columns = result.columns
    assert list(columns)[-2:] == ["filter.psi", "filter.vartheta"]
    T = document["system"]["instances"]["filter"]["start"]["T"]
    a = math.exp(-0.001 / T)
    # y_{n+1} = a y_n + (1 - a) u_n with u_n = camera.psi at t_n (Gauss-Seidel: camera first)
    expected = lfilter([0.0, 1.0 - a], [1.0, -a], columns["camera.psi"])
    np.testing.assert_allclose(columns["filter.psi"], expected, rtol=0, atol=1e-15)
    assert result.scenario.system.components["filter"].model_identifier == "AngleFilter"


def test_system_section_errors_name_file_key_value(fmu_dir):
    cases = [
        ({"instances": {"f": {"fmu": "NoSuchFmu"}}}, r"system.instances.f.fmu: 'NoSuchFmu'"),
        ({"instances": {"plant": {"fmu": "AngleFilter"}}}, r"system.instances.plant: 'plant'"),
        ({"loops": 1},
         r"system.loops: 'loops' is not allowed: unknown key; did you mean 'loop'"),
        ({"instances": {"f": {"fmu": "AngleFilter", "start": {"Tau": 1}}}},
         r"system.instances.f.start.Tau: 'Tau' is not allowed: unknown key; allowed: T, "),
        ({"instances": {"f": {"fmu": "AngleFilter"}},
          "connections": [{"source": "camera.u", "target": "f.psi_measured"}]},
         r"camera.u -> f.psi_measured: units differ \(camera.u in px, f.psi_measured in rad"),
        ({"remove": [{"source": "plant.x", "target": "controller.y"}]},
         r"plant.x -> controller.y is not a connection of the loop"),
    ]  # fmt: skip
    for system, message in cases:
        with pytest.raises(ScenarioError, match=message):
            load_scenario(_regulation(system=system))


# -- SSP ----------------------------------------------------------------------------------------
def test_exported_ssp_runs_to_the_same_bits_as_its_yaml(tmp_path, fmu_dir):
    document = _regulation(stop_time=3.0)
    path = export_ssp(document, tmp_path / "regulation.ssp")
    yaml_run = run_scenario(document, write=False)
    with load_ssp(path) as system:
        assert [s.name for s in system.instances] == ["camera", "controller", "plant", "reference"]
        ssp_run = system.run(write=False)
    assert set(ssp_run.columns) == set(yaml_run.columns)
    for name, values in yaml_run.columns.items():
        np.testing.assert_array_equal(ssp_run.columns[name], values, err_msg=name)


def test_exported_filtered_camera_ssp_runs_to_the_same_bits(tmp_path, fmu_dir, capsys):
    """A system section survives export: the SSP of filtered_camera.yaml (five instances)
    runs with ``cosim run FILE.ssp`` and gives the YAML run's trajectories bit for bit."""
    document = read_document(SCENARIOS / "filtered_camera.yaml")
    document["stop_time"] = 1.0
    path = export_ssp(document, tmp_path / "filtered.ssp")
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 0
    assert "filter AngleFilter (AngleFilter.fmu)" in capsys.readouterr().out
    with load_ssp(path) as system:
        assert [s.name for s in system.instances] == [
            "camera", "filter", "controller", "plant", "reference"
        ]  # fmt: skip
        ssp_run = system.run(write=False)
    yaml_run = run_scenario(document, write=False)
    for name, values in yaml_run.columns.items():
        np.testing.assert_array_equal(ssp_run.columns[name], values, err_msg=name)


SSD_TEMPLATE = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="chain"
  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
  xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
  <ssd:System name="chain">
    <ssd:Elements>
      <ssd:Component name="source" type="application/x-fmu-sharedlibrary"
          source="resources/CSine.fmu">
        <ssd:Connectors>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="source.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="gain" type="application/x-fmu-sharedlibrary"
          source="resources/CGain.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="gain">
                <ssv:Parameters>
                  <ssv:Parameter name="k"><ssv:Real value="3.0"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="integral" type="application/x-fmu-sharedlibrary"
          source="resources/CIntegrator.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="source" startConnector="y" endElement="gain"
          endConnector="u"/>
      <ssd:Connection startElement="gain" startConnector="y" endElement="integral"
          endConnector="u"/>
    </ssd:Connections>
    EXTRA
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="1.0">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.001"/></osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="source"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssv:Parameters>
    <ssv:Parameter name="amplitude"><ssv:Real value="1.5"/></ssv:Parameter>
    <ssv:Parameter name="omega"><ssv:Real value="2.0" unit="rad/s"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def _hand_written_ssp(folder, c_fmus, replace=("EXTRA", "")):
    path = folder / "chain.ssp"
    with zipfile.ZipFile(path, "w") as archive:
        ssd = SSD_TEMPLATE.replace(*replace).replace("EXTRA", "")
        archive.writestr("SystemStructure.ssd", ssd)
        archive.writestr("source.ssv", SSV)
        for name in ("CSine", "CGain", "CIntegrator"):
            archive.write(c_fmus[name], f"resources/{name}.fmu")
    return path


def _chain_closed_form(t: np.ndarray, delay: int) -> np.ndarray:
    """integral.y of sine (A 1.5, omega 2) -> gain 3 -> integrator (tests/test_systems.py)."""
    n = np.round(t / 0.001).astype(int)
    terms = n if delay == 0 else np.maximum(n - 1, 0)
    first = 0.002 if delay == 0 else 0.0
    safe = np.maximum(terms, 1)
    sums = np.sin(first + (safe - 1) * 0.001) * np.sin(safe * 0.001) / np.sin(0.001)
    return 0.001 * 3.0 * 1.5 * np.where(terms > 0, sums, 0.0)


@needs_cc
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_hand_written_ssp_with_an_ssv_runs_to_its_closed_form(tmp_path, c_fmus, algorithm):
    path = _hand_written_ssp(tmp_path, c_fmus)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--algorithm", algorithm]) == 0
    columns = _read_csv(out / "results.csv")
    delay = 0 if algorithm == "gauss-seidel" else 1
    # the CSV keeps 17 significant digits: the closed form to 1e-9
    np.testing.assert_allclose(
        columns["integral.y"], _chain_closed_form(columns["time"], delay), rtol=0, atol=1e-9
    )


@needs_cc
@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("EXTRA", "<ssd:SignalDictionaries/>",
         r"SystemStructure.ssd: ssd:SignalDictionaries: '...' is not allowed: not supported"),
        ("<ssd:Elements>", '<ssd:Elements><ssd:System name="inner"/>',
         r"System 'inner': '...' is not allowed: not supported: nested systems"),
    ],
)  # fmt: skip
def test_unsupported_ssp_elements_are_errors_naming_them(
    tmp_path, c_fmus, capsys, old, new, message
):
    path = _hand_written_ssp(tmp_path, c_fmus, replace=(old, new))
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert len(error.strip().splitlines()) == 1
    assert str(path) in error
    assert re.search(message, error)


@needs_cc
def test_unit_conversion_on_a_connection_is_refused(tmp_path, c_fmus, capsys):
    connection = 'endElement="gain"\n          endConnector="u"/>'
    transformed = (
        'endElement="gain"\n          endConnector="u">'
        '<ssc:LinearTransformation factor="2.0"/></ssd:Connection>'
    )
    path = _hand_written_ssp(tmp_path, c_fmus, replace=(connection, transformed))
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "Connection source.y -> gain.u: ssc:LinearTransformation" in capsys.readouterr().err


@needs_cc
def test_c_fmu_ssp_in_libcosim_matches_our_jacobi_run(tmp_path, c_fmus):
    pytest.importorskip("libcosimpy")
    from pendulum3d.cosim.ssp import run_ssp_in_subprocess

    path = _hand_written_ssp(tmp_path, c_fmus)
    columns = ("source.y", "gain.y", "integral.y")
    theirs, _ = run_ssp_in_subprocess(path, 1.0, 0.01, columns)
    with load_ssp(path, algorithm="jacobi") as system:
        ours = system.run(write=False)
    rows = slice(1, None)  # libcosim records from the first step on
    np.testing.assert_allclose(theirs["time"], ours.columns["time"][rows], rtol=0, atol=1e-12)
    for column in columns:
        np.testing.assert_allclose(
            theirs[column], ours.columns[column][rows], rtol=0, atol=1e-12, err_msg=column
        )
