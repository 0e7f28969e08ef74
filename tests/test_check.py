"""`cosim check`: the validators and both smoke runs, on our FMUs and on broken ones."""

from __future__ import annotations

import csv
import json
import re
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from pendulum3d.cosim import check as check_module
from pendulum3d.cosim.build import build_all
from pendulum3d.cosim.check import CHECKS, check_fmu, reference_files, simulate_reference
from pendulum3d.cosim.cli import main
from pendulum3d.cosim.native import LINUX_BINARY
from pendulum3d.fmus.catalogue import FMUS

pytest.importorskip("libcosimpy")
pytest.importorskip("fmu_manipulation_toolbox")


def _rewrite(fmu: Path, target: Path, replace: dict[str, bytes | None]) -> Path:
    """Copy ``fmu`` to ``target`` with some entries replaced (None: removed)."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(target, "w") as copy:
        for entry in source.infolist():
            if entry.filename in replace:
                if replace[entry.filename] is not None:
                    copy.writestr(entry, replace[entry.filename])
            else:
                copy.writestr(entry, source.read(entry))
    return target


def _description(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as archive:
        return archive.read("modelDescription.xml").decode()


@pytest.fixture(scope="module")
def shipped(fmu_dir) -> dict[str, Path]:
    return build_all(fmu_dir)


def test_check_passes_on_every_fmu_we_ship(shipped, fmu_dir, capsys):
    """Every FMU of the folder, ours among them; the folder also holds the FMUs of the laws
    that runs (and tests, in any order) built there, and check takes them too."""
    assert set(shipped) == set(FMUS)  # plant, camera, reference, every registered controller
    in_folder = len(list(fmu_dir.glob("*.fmu")))
    assert main(["check"]) == 0
    table = capsys.readouterr().out
    for identifier in shipped:
        row = next(line for line in table.splitlines() if line.startswith(f"{identifier}.fmu"))
        assert row.split()[1:] == ["ok"] * len(CHECKS), row
    assert f"{in_folder} of {in_folder} FMUs passed every check" in table


def test_an_output_missing_from_initial_unknowns_fails_fmpy(shipped, tmp_path, capsys):
    text = _description(shipped["Reference"])
    broken = re.sub(r"<InitialUnknowns>.*?</InitialUnknowns>", "", text, flags=re.S)
    assert broken != text
    fmu = _rewrite(
        shipped["Reference"], tmp_path / "Reference.fmu", {"modelDescription.xml": broken.encode()}
    )
    result = check_fmu(fmu, ("fmpy", "xsd", "semantic"))
    assert result.failures["fmpy"] and not result.failures["xsd"]
    assert not result.passed
    assert main(["check", "--only", "fmpy", str(fmu)]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_semantic_and_xsd_violations_are_found(shipped, tmp_path):
    text = _description(shipped["Reference"])
    unlisted = re.sub(r"<Outputs>.*?</Outputs>", "<Outputs/>", text, flags=re.S)
    fmu = _rewrite(
        shipped["Reference"], tmp_path / "Unlisted.fmu", {"modelDescription.xml": unlisted.encode()}
    )
    semantic = check_fmu(fmu, ("semantic",)).failures["semantic"]
    assert any("r_x" in problem and "<Outputs>" in problem for problem in semantic)
    bogus = text.replace('causality="output"', 'causality="bogus"', 1)
    fmu = _rewrite(
        shipped["Reference"], tmp_path / "Bogus.fmu", {"modelDescription.xml": bogus.encode()}
    )
    assert check_fmu(fmu, ("xsd",)).failures["xsd"]


def test_an_fmu_whose_binary_cannot_load_fails_both_smoke_runs(shipped, tmp_path):
    binary = LINUX_BINARY.format(model_identifier="Reference")
    fmu = _rewrite(shipped["Reference"], tmp_path / "Reference.fmu", {binary: b"not an ELF"})
    result = check_fmu(fmu, ("master", "libcosim"))
    assert result.failures["master"] and result.failures["libcosim"]
    assert check_fmu(fmu, ("fmpy",)).passed  # the model description itself is fine


def test_bad_input_exits_2(tmp_path, capsys):
    text = tmp_path / "notes.fmu"
    text.write_text("not a zip")
    assert main(["check", str(text)]) == 2
    assert "not a zip" in capsys.readouterr().err
    assert main(["check", str(tmp_path / "missing.fmu")]) == 2
    assert main(["check", "--only", "speed", str(text)]) == 2


def test_every_fmu_ships_a_readme_listing_its_variables(shipped):
    for identifier, fmu in shipped.items():
        description = fmpy.read_model_description(str(fmu))
        with zipfile.ZipFile(fmu) as archive:
            readme = archive.read("documentation/readme.md").decode()
            assert "documentation/index.html" in archive.namelist()
        for variable in description.modelVariables:
            row = next(
                (line for line in readme.splitlines() if line.startswith(f"| {variable.name} |")),
                None,
            )
            assert row is not None, f"{identifier}: {variable.name} missing from the readme"
            if variable.unit:
                assert f"| {variable.unit} |" in row
            if variable.causality == "parameter" and variable.type == "Real":
                listed = row.split("|")[5].strip()
                assert float(listed) == pytest.approx(float(variable.start)), variable.name


def test_golden_every_fmu_reproduces_its_shipped_reference_result(shipped):
    """Golden files fmus/<id>/<id>_ref.csv: what a user's import of the FMU must reproduce.

    Written by the code itself (``cosim check --write-references``, which prints what
    changed), so they catch changes, not errors.
    """
    for identifier, fmu in shipped.items():
        setup_file, result_file = reference_files(identifier)
        with open(result_file, newline="") as file:
            rows = list(csv.reader(file))
        expected = dict(zip(rows[0], np.array(rows[1:], dtype=float).T, strict=True))
        result = simulate_reference(fmu, json.loads(setup_file.read_text()))
        assert len(result) == len(expected["time"]) > 5, identifier
        with zipfile.ZipFile(fmu) as archive:
            assert result_file.name in {Path(n).name for n in archive.namelist()}
        for name in expected:
            np.testing.assert_allclose(
                result[name], expected[name], rtol=1e-7, atol=1e-10, err_msg=f"{identifier}.{name}"
            )


def test_write_references_prints_what_changed(shipped, tmp_path, monkeypatch):
    """`cosim check --write-references` names each changed column, value before and after."""
    setup, result = reference_files("Reference")
    copies = tmp_path / setup.name, tmp_path / result.name
    copies[0].write_text(setup.read_text())
    monkeypatch.setattr(check_module, "reference_files", lambda identifier: copies)

    def rewrite() -> list[str]:
        path, changes = check_module.write_reference_result("Reference", shipped["Reference"])
        assert path == copies[1]
        return changes

    assert rewrite() == ["new file"]
    assert rewrite() == []
    header, *rows = copies[1].read_text().splitlines()
    r_x = next(csv.reader([header])).index("r_x")
    row = rows[40].split(",")
    written, row[r_x] = float(row[r_x]), "0.125"
    rows[40] = ",".join(row)
    copies[1].write_text("\n".join([header, *rows]) + "\n")
    assert rewrite() == [
        f"r_x: max |change| {abs(written - 0.125):.3g} at row 40 (0.125 -> {written!r})"
    ]
