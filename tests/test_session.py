"""A run advanced in pieces (``Master.session``, ``Session.advance_to``) equals one run."""

from __future__ import annotations

import numpy as np
import pytest

from pendulum3d.cosim.master import SystemDefinitionError
from pendulum3d.cosim.run import loop_master, our_fmus
from pendulum3d.cosim.scenario import load_scenario
from pendulum3d.cosim.system import assemble
from pendulum3d.cosim.time_grid import GridError
from tests.conftest import SCENARIOS

STOP = 0.4
FRAME = 0.008  # the camera's period in regulation.yaml


def _loop(stop_time=STOP):
    scenario = load_scenario(SCENARIOS / "regulation.yaml", stop_time=stop_time)
    specs, connections = assemble(scenario.components, our_fmus(scenario), scenario.system)
    return scenario, specs, connections


def _without_controller(specs, connections):
    """The loop with the controller taken out: the plant's voltages are the caller's."""
    specs = [spec for spec in specs if spec.name != "controller"]
    connections = [c for c in connections if "controller" not in (c.source[:10], c.target[:10])]
    return specs, connections


def assert_bit_identical(one: dict, other: dict) -> None:
    assert sorted(one) == sorted(other)
    for name, values in one.items():
        assert values.dtype == other[name].dtype == np.float64, name
        assert np.array_equal(values.view(np.uint64), other[name].view(np.uint64)), name


def _in_pieces(session, piece: float) -> None:
    k = 1
    while not session.done:
        session.advance_to(min(k * piece, session.stop_time))
        k += 1


@pytest.mark.parametrize("piece", [FRAME, 0.003])
def test_a_run_in_pieces_equals_one_piece_on_every_column_to_the_last_bit(piece):
    scenario, specs, connections = _loop()
    whole = loop_master(scenario, specs, connections).run(STOP)
    with loop_master(scenario, specs, connections).session(STOP) as session:
        _in_pieces(session, piece)
        pieces = session.result()
    assert whole.stop is None and pieces.stop is None
    assert pieces.steps == whole.steps == 400
    assert len(whole.columns) > 30 and whole.columns["time"].size == 41
    assert_bit_identical(whole.columns, pieces.columns)
    assert np.ptp(whole.columns["camera.psi"]) > 1e-4  # a moving pendulum, noisy camera


def _voltage_run(piece: float) -> tuple[dict, list[float]]:
    """The loop without its controller: 0.5 V on x for 10 frames, then 0, set every frame
    (advanced in ``piece``); the reference's r_x read at every frame."""
    scenario, specs, connections = _loop()
    specs, connections = _without_controller(specs, connections)
    external = ("plant.V_x", "plant.V_y", "reference.r_x")
    seen = []
    master = loop_master(scenario, specs, connections, external=external)
    with master.session(STOP) as session:
        V_x, index = session.slot("plant.V_x")
        for frame in range(round(STOP / FRAME)):
            V_x[index] = 0.5 if frame < 10 else 0.0
            session.set_input("plant.V_y", -0.25)
            seen.append(session.value("reference.r_x"))
            steps = round(FRAME / piece)
            for j in range(1, steps + 1):
                session.advance_to((frame + j / steps) * FRAME)
        return session.result().columns, seen


def test_inputs_set_between_pieces_drive_the_plant_the_same_however_the_run_is_cut():
    columns, seen = _voltage_run(FRAME)
    finer, _ = _voltage_run(0.002)
    assert_bit_identical(columns, finer)
    x, y, time = columns["plant.x"], columns["plant.y"], columns["time"]
    assert x[np.searchsorted(time, 0.08)] > 3e-4  # pushed by 0.5 V for 80 ms
    assert y[-1] < -3e-4  # -0.25 V all along
    assert seen == [0.0] * len(seen)  # the regulation reference


def test_bad_uses_of_a_session_are_refused():
    scenario, specs, connections = _loop(0.02)
    with pytest.raises(SystemDefinitionError, match="'plant.V_x': a connection feeds"):
        loop_master(scenario, specs, connections, external=["plant.V_x"]).session(0.02)
    with pytest.raises(SystemDefinitionError, match="'plant.nothing': no input or output"):
        loop_master(scenario, specs, connections, external=["plant.nothing"]).session(0.02)
    with loop_master(scenario, specs, connections).session(0.02) as session:
        with pytest.raises(KeyError, match="not an external input"):
            session.set_input("plant.V_x", 1.0)
        with pytest.raises(KeyError, match="not a connected or external variable"):
            session.slot("plant.nothing")
        session.advance_to(0.01)
        assert session.time == pytest.approx(0.01) and session.k == 10
        for bad in (0.005, 0.0105, 0.03):  # backwards, off the grid, beyond the stop
            with pytest.raises(GridError, match=f"advance_to\\({bad}\\)"):
                session.advance_to(bad)
        assert session.advance_to(0.02) is None and session.done
        assert session.result().columns["time"].size == 3
