"""Opening an FMU archive safely and reading what it declares (ours and foreign alike).

Used by the scenario loader (the parameters a scenario may set, the loop's interface) and
by ``cosim check``: an archive is refused before anything is extracted if it is not a
zip, lacks ``modelDescription.xml``, or holds a member that would escape the extraction
folder (``../../evil.sh``, ``/etc/passwd``).
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from pendulum3d.fmus.glue import CHOICES_MARK


class FmuArchiveError(ValueError):
    """The file is not a usable FMU; the message says why (without the file name)."""


@dataclass(frozen=True)
class Parameter:
    """What an FMU parameter accepts."""

    name: str
    kind: str  # "Real", "Integer", "Enumeration", "Boolean" or "String"
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    default: Any = None


#: One version of a file: (resolved path, modification time [ns], size [bytes]).
FileVersion = tuple[Path, int, int]


def file_version(path: Path | str) -> FileVersion:
    """The key under which what is read from ``path`` is remembered until the file changes
    (OSError if it does not exist): a study reads the same FMUs for every case."""
    path = Path(path).resolve()
    stat = path.stat()
    return path, stat.st_mtime_ns, stat.st_size


def require_archive(path: Path) -> None:
    """Raise :class:`FmuArchiveError` unless ``path`` is a safe zip with a model description.

    An archive found safe is not read again until it changes (:func:`file_version`).
    """
    path = Path(path)
    if not path.is_file():
        raise FmuArchiveError("no such file")
    _require_archive(file_version(path))


@lru_cache(maxsize=64)
def _require_archive(version: FileVersion) -> None:
    """:func:`require_archive` of one version of a file (only a safe one is remembered)."""
    path = version[0]
    if not zipfile.is_zipfile(path):
        raise FmuArchiveError("not an FMU (not a zip archive)")
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    if "modelDescription.xml" not in names:
        raise FmuArchiveError("not an FMU (no modelDescription.xml)")
    root = Path("/fmu-root")
    for member in names:
        resolved = (root / member).resolve()
        if member.startswith("/") or root not in (resolved, *resolved.parents):
            raise FmuArchiveError(f"unsafe archive member {member!r} escapes the FMU")


def read_description(path: Path):
    """The FMU's model description (fmpy), after :func:`require_archive`; whether the
    master can run it says :func:`pendulum3d.cosim.fmi.check_supported`.

    Parsed once per version of the file (:func:`model_description`).
    """
    path = Path(path).resolve()
    require_archive(path)
    try:
        description = model_description(path)
    except Exception as error:  # noqa: BLE001 - any parse failure is the file's fault
        text = str(error).strip()
        first_line = text.splitlines()[0] if text else type(error).__name__
        raise FmuArchiveError(f"malformed modelDescription.xml ({first_line})") from None
    return description


def model_description(path: Path | str):
    """fmpy's model description of ``path``, parsed once per version of the file
    (:func:`file_version`: the master opens the same FMUs for every case of a study)."""
    return _parsed(file_version(path))


@lru_cache(maxsize=64)
def _parsed(version: FileVersion):
    import fmpy

    return fmpy.read_model_description(str(version[0]), validate=False)


def parameter_table(description) -> dict[str, Parameter]:
    """The parameters an FMU declares: name -> :class:`Parameter` (start value as default)."""
    table = {}
    for variable in description.modelVariables:
        if variable.causality != "parameter":
            continue
        text = variable.description or ""
        choices: tuple[str, ...] = ()
        if variable.type == "String" and text.endswith(")") and CHOICES_MARK in text:
            choices = tuple(text.rsplit(CHOICES_MARK, 1)[1][:-1].split(", "))
        table[variable.name] = Parameter(
            variable.name,
            variable.type,
            variable.unit or "",
            _number_or_none(variable.min),
            _number_or_none(variable.max),
            choices,
            _typed_start(variable),
        )
    return table


def _typed_start(variable) -> Any:
    start = variable.start
    if start is None:
        return None
    if variable.type == "Real":
        return _number_or_none(start)
    if variable.type in ("Integer", "Enumeration"):
        return int(start)
    if variable.type == "Boolean":
        return start in (True, "true", "1", 1)
    return start


def _number_or_none(value) -> float | None:
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None
