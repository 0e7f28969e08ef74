"""`cosim report`: report.html parses, every embedded image and video decodes, nothing
outside the page is referred to; a run's page lists the FMUs with their digests; a
comparison's page has its table."""

from __future__ import annotations

import base64
import hashlib
import io
import json
from html.parser import HTMLParser

import pytest
from PIL import Image

from pendulum3d.cosim.cli import main
from pendulum3d.cosim.results import read_mat
from pendulum3d.cosim.scenario import load_scenario

from .test_animate import written_run

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="MP4 needs the animate extra")


@pytest.fixture(scope="module")
def circle_run(tmp_path_factory):
    """The first 2 s of circle_ramp, written without plots."""
    return written_run(tmp_path_factory, "circle_ramp", stop_time=2.0)


class Page(HTMLParser):
    """Every tag with its attributes, and the text of the page."""

    def __init__(self, text: str):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)


def _embedded(page: Page) -> list[tuple[str, bytes]]:
    """(MIME type, bytes) of every src of the page; each must be a base64 data URI."""
    found = []
    for _, attributes in page.tags:
        for name in ("src", "href"):
            if name in attributes:
                value = attributes[name]
                assert value.startswith("data:") and ";base64," in value, value[:60]
                mime, _, data = value[len("data:") :].partition(";base64,")
                found.append((mime, base64.b64decode(data, validate=True)))
    return found


def _check_self_contained(text: str, tmp_path) -> list[str]:
    assert "http://" not in text and "https://" not in text
    page = Page(text)
    assert page.tags[0][0] == "html" and any(tag == "body" for tag, _ in page.tags)
    kinds = []
    for n, (mime, data) in enumerate(_embedded(page)):
        if mime == "video/mp4":
            path = tmp_path / f"embedded{n}.mp4"
            path.write_bytes(data)
            assert imageio_ffmpeg.count_frames_and_secs(str(path))[0] > 0
        else:
            with Image.open(io.BytesIO(data)) as image:
                image.load()
                assert image.format.lower() == mime.split("/")[1] and image.width > 100
        kinds.append(mime)
    return kinds


def test_a_runs_report_is_self_contained_with_metrics_figures_animation_and_fmus(
    circle_run, tmp_path
):
    animation = tmp_path / "animation.mp4"
    assert main(["animate", str(circle_run), "--fps", "5", "--out", str(animation)]) == 0
    folder = tmp_path / "run"
    folder.mkdir()
    for path in circle_run.iterdir():
        (folder / path.name).write_bytes(path.read_bytes())
    (folder / "animation.mp4").write_bytes(animation.read_bytes())
    assert main(["report", str(folder)]) == 0
    text = (folder / "report.html").read_text()
    kinds = _check_self_contained(text, tmp_path)
    # the run was written without plots: the four figure views drawn from results.mat
    assert kinds.count("image/png") == 4 and kinds.count("video/mp4") == 1
    metrics = json.loads((folder / "metrics.json").read_text())
    assert f"{metrics['max_abs_psi_deg']:.6g}" in text
    scenario = load_scenario(folder / "scenario.yaml")
    from pendulum3d.cosim.run import our_fmus

    built = our_fmus(scenario)
    for instance, component in scenario.components.items():
        digest = hashlib.sha256(built[component.model_identifier].read_bytes()).hexdigest()
        assert f"<td>{instance}</td><td>{component.model_identifier}</td>" in text
        assert digest in text


def test_a_comparisons_report_has_its_table_and_plots(circle_run, tmp_path):
    from pendulum3d.cosim.compare import ControllerRun, write_comparison

    scenario = load_scenario(circle_run / "scenario.yaml")
    columns = read_mat(circle_run / "results.mat")
    metrics = json.loads((circle_run / "metrics.json").read_text())
    table = {"fell": False, "max_abs_psi_deg": metrics["max_abs_psi_deg"]}
    folder = tmp_path / "compare"
    write_comparison(folder, scenario, [ControllerRun("robust_tracking", columns, metrics, table)])
    assert main(["report", str(folder)]) == 0
    text = (folder / "report.html").read_text()
    assert _check_self_contained(text, tmp_path) == ["image/png"] * 4
    assert "<td>robust_tracking</td><td>False</td>" in text


def test_a_folder_without_results_exits_2_with_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(tmp_path) in err and "not a results folder" in err
