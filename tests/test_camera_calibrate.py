"""``cosim calibrate``: Table 5.1-like report, JSON contract, plot and bad input."""

from __future__ import annotations

import json

import pytest

from pendulum3d.cosim.cli import main
from tests.conftest import SCENARIOS


def test_json_has_49_points_and_mses_of_the_order_of_table_5_1(capsys):
    assert main(["calibrate", "--json", "--alpha-deg", "1", "--theta-deg", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_points"] == 49 and len(result["points"]) == 49
    # Table 5.1: 5.53e-8 and 6.77e-8 m^2.
    assert 1.5e-8 < result["mse_x_m2"] < 2e-7 and 1.5e-8 < result["mse_y_m2"] < 2e-7
    assert set(result["parameters"]) == {
        "N_XU", "N_XV", "N_X", "N_YU", "N_YV", "N_Y", "D_U", "D_V"
    }  # fmt: skip
    assert result["max_abs_difference_scipy_opencv_m"] < 1e-7
    first = result["points"][0]
    assert (first["X"], first["Y"]) == (-0.075, 0.075)
    assert abs(first["X_hat"] - first["X"] - first["dX"]) < 1e-15
    # The translation (5.6)/(5.7) of a table tilted by 1 deg: l sin(1 deg) / 0.5 mm per px.
    translation = result["translation_px"]
    assert abs(translation["u_p"] - translation["u_b"]) == pytest.approx(
        0.5 * 0.0174524 / 0.0005, rel=0.02
    )


def test_table_and_plot(capsys, tmp_path):
    plot = tmp_path / "calibration.png"
    assert main(["calibrate", "--plot", str(plot)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[:2] == ["No.", "X"]
    assert [line.split()[0] for line in lines[2:51]] == [str(i) for i in range(1, 50)]
    assert any(line.startswith("MSE X =") for line in lines)
    assert plot.stat().st_size > 10_000


def test_bad_input_exits_2_with_one_line(capsys, tmp_path):
    assert main(["calibrate", "--gamma-deg", "45"]) == 2
    assert main(["calibrate", "--plot", str(tmp_path / "missing" / "x.png")]) == 2
    assert main(["calibrate", "--pattern-error", "-1"]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 3 and all(line.startswith("cosim calibrate: error:") for line in errors)


def test_scenario_camera_is_calibrated_and_flags_override_it(capsys):
    assert main(["calibrate", "--json", "--scenario", str(SCENARIOS / "tilted.yaml")]) == 0
    tilted = json.loads(capsys.readouterr().out)
    assert tilted["camera"]["alpha"] == pytest.approx(0.0174533, rel=1e-5)
    assert tilted["camera"]["gamma"] == pytest.approx(-0.0157080, rel=1e-5)
    assert (
        main(
            [
                "calibrate",
                "--json",
                "--scenario",
                str(SCENARIOS / "tilted.yaml"),
                "--alpha-deg",
                "0",
            ]
        )
        == 0
    )
    level = json.loads(capsys.readouterr().out)
    assert level["camera"]["alpha"] == 0.0 and level["camera"]["theta"] == tilted["camera"]["theta"]
