"""A user's own control law as a controller FMU: ``controller: {law: my_law.py:MyLaw}``.

The scenario names a Python file (relative to the scenario file) and a class in it with the
interface of the package's laws, ``reset()`` and
``step(psi, vartheta, x, y, r_x, r_y, h) -> (V_x, V_y)`` [rad, rad, m, m, m, m, s -> V, V].
The class may declare parameters as a class attribute
``parameters = {name: (default, unit, description)}``; they become FMU parameters (with
their units in the model description), set from ``controller.parameters`` of the scenario,
and the FMU sets each one as an attribute of the law before ``reset()``.

:func:`read_law` checks the file, the class, its methods and the declaration here, in the
host, so that a mistake is one line of bad input; :func:`build_law` builds the FMU (shell:
:mod:`pendulum3d.fmus.user_controller`) into the FMU folder of the run, never into the
installed package, and again only when the file's content changes (the build digest covers
it).  An exception raised by the law while it runs is an FMU error of the run.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import re
import sys
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from pendulum3d.cosim.build import build_source
from pendulum3d.cosim.fmu_archive import FileVersion, file_version
from pendulum3d.cosim.scenario.schema import ScenarioError, is_number
from pendulum3d.fmus import user_controller
from pendulum3d.fmus.catalogue import FMUS, GLUE_FILES, FmuSource
from pendulum3d.fmus.controller import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from pendulum3d.fmus.glue import UNITS
from pendulum3d.fmus.user_controller import LAW_FOLDER, UserLawSlave

__all__ = ["LAW_KEYS", "UserLaw", "absolute_law", "build_law", "is_law", "law_label", "read_law"]

#: What ``controller.law`` allows.
LAW_FORMAT = "path/to/file.py:ClassName (a Python file relative to the scenario file)"
#: The methods a law must have, as the package's laws.
STEP_SIGNATURE = "step(psi, vartheta, x, y, r_x, r_y, h) -> (V_x, V_y)"
#: The packages of ours a law's file may import (bundled into its FMU, renamed).
IMPORTABLE_PACKAGES = ("plant", "camera", "controllers")
_PACKAGE_IMPORT = re.compile(
    r"^\s*(?:from|import)\s+pendulum3d\.(" + "|".join(IMPORTABLE_PACKAGES) + r")\b", re.MULTILINE
)
#: Names a law's parameter may not take: the interface and the attributes of the FMU's slave.
_TAKEN = {v.name for v in CONTROLLER_INPUTS + CONTROLLER_OUTPUTS}


@dataclass(frozen=True)
class UserLaw:
    """A user's law as checked by :func:`read_law`.

    Attributes
    ----------
    path : Path
        The Python file (absolute).
    class_name : str
        The law's class in it; also the FMU's model identifier.
    declared : dict
        Parameter name -> (default, unit, description), defaults as float, bool or str.
    """

    path: Path
    class_name: str
    declared: dict


#: The keys of a ``controller`` section with a law.
LAW_KEYS = ("law", "parameters")


def is_law(controller: str) -> bool:
    """Whether ``controller`` (a controller id, as on the command line) names a law."""
    return isinstance(controller, str) and ".py:" in controller


def absolute_law(value: str, folder: Path) -> str:
    """``file.py:Class`` with the file made absolute against ``folder``."""
    file_part, _, class_name = value.rpartition(":")
    path = Path(file_part).expanduser()
    return f"{path if path.is_absolute() else (folder / path).resolve()}:{class_name}"


def law_label(value: str) -> str:
    """The name under which a law runs (results, tables, plots): its class name."""
    return value.rpartition(":")[2]


def read_law(source: str, value, folder: Path | None) -> UserLaw:
    """Check ``controller.law`` and what it names.

    Parameters
    ----------
    source : str
        The scenario file, for error messages.
    value : str
        ``path/to/file.py:ClassName``.
    folder : Path or None
        The folder a relative path is relative to (the scenario's; None: the working folder).

    Raises
    ------
    ScenarioError
        The value is malformed; the file does not exist or fails to import; the class does
        not exist, cannot be made without arguments or lacks ``reset()`` or ``step(...)``;
        its ``parameters`` are not a declaration ``{name: (default, unit, description)}``.
    """
    key = "controller.law"
    file_part, _, class_name = value.rpartition(":") if isinstance(value, str) else ("", "", "")
    if not file_part.endswith(".py") or not class_name.isidentifier():
        raise ScenarioError(source, key, value, LAW_FORMAT)
    path = Path(file_part).expanduser()
    if not path.is_absolute() and folder is not None:
        path = folder / path
    path = path.resolve()
    if not path.is_file():
        raise ScenarioError(source, key, value, f"{LAW_FORMAT}; there is no file {path}")
    try:
        module = _executed(file_version(path))
    except Exception as error:  # noqa: BLE001 - any failure of the user's file is bad input
        raise ScenarioError(
            source, key, value, f"a file that runs ({_where(error, path)})"
        ) from None
    law = getattr(module, class_name, None)
    if not inspect.isclass(law):
        defined = sorted(
            name
            for name, member in vars(module).items()
            if inspect.isclass(member) and member.__module__ == module.__name__
        )
        raise ScenarioError(
            source, key, value,
            f"a class of {path.name} (it defines: {', '.join(defined) or 'no class'})",
        )  # fmt: skip
    if class_name in FMUS:
        raise ScenarioError(
            source, key, value, f"a class name other than the package's FMUs' ({class_name})"
        )
    _check_methods(source, key, value, law)
    declared = _declaration(source, key, value, law)
    return UserLaw(path, class_name, declared)


def _check_methods(source: str, key: str, value: str, law: type) -> None:
    try:
        inspect.signature(law).bind()
    except (TypeError, ValueError):
        raise ScenarioError(
            source, key, value, f"a class made without arguments ({law.__name__}() is not)"
        ) from None
    for method, arguments in (("reset", 0), ("step", 7)):
        function = getattr(law, method, None)
        try:
            inspect.signature(function).bind(None, *[0.0] * arguments)
        except (TypeError, ValueError):
            problem = "has no" if function is None else "has another signature of"
            raise ScenarioError(
                source, key, value,
                f"a class with reset() and {STEP_SIGNATURE} ({law.__name__} {problem} {method})",
            ) from None  # fmt: skip


def _declaration(source: str, key: str, value: str, law: type) -> dict:
    """The law's ``parameters`` as name -> (default, unit, description)."""
    declared = getattr(law, "parameters", {})
    allowed = "parameters as {name: (default, unit, description)}"
    if not isinstance(declared, dict):
        raise ScenarioError(source, key, value, f"{allowed} ({law.__name__}.parameters is not)")
    checked = {}
    for name, entry in declared.items():
        where = f"{allowed} ({law.__name__}.parameters[{name!r}]"
        if not isinstance(name, str) or not name.isidentifier() or name.startswith("_"):
            raise ScenarioError(source, key, value, f"{where}: a name without leading _)")
        if name in _TAKEN or hasattr(UserLawSlave, name):
            raise ScenarioError(source, key, value, f"{where}: a name the FMU does not use)")
        if not isinstance(entry, tuple | list) or len(entry) != 3:
            raise ScenarioError(source, key, value, f"{where}: three values)")
        default, unit, description = entry
        if isinstance(default, bool | str):
            typed = default
        elif is_number(default):
            typed = float(default)
        else:
            raise ScenarioError(source, key, value, f"{where}: a number, bool or str default)")
        if unit not in ("", *UNITS) or (unit and not isinstance(typed, float)):
            units = ", ".join(UNITS)
            raise ScenarioError(source, key, value, f"{where}: a number's unit, one of {units})")
        if not isinstance(description, str):
            raise ScenarioError(source, key, value, f"{where}: a str description)")
        checked[name] = (typed, unit, description)
    return checked


@lru_cache(maxsize=16)
def _executed(version: FileVersion):
    """The user's module, executed in this process once per version of the file."""
    path = version[0]
    name = f"_pendulum3d_user_law_{hashlib.sha256(str(path).encode()).hexdigest()[:16]}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickling look the module up
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def _where(error: BaseException, path: Path) -> str:
    """``Type: message, line n`` of an exception raised by the file ``path``."""
    text = f"{type(error).__name__}: {error}".strip().splitlines()[0]
    if isinstance(error, SyntaxError) and error.lineno is not None:
        return text  # its message already ends in (file, line n)
    lines = [f.lineno for f in inspect.getinnerframes(error.__traceback__, 0)
             if Path(f.filename) == path]  # fmt: skip
    return f"{text}, line {lines[-1]}" if lines else text


def shell_text(law: UserLaw) -> str:
    """The generated shell of the law's FMU (``pendulum3d_user_law_<Class>.py``)."""
    return (
        f'"""{law.class_name}.fmu: the control law {law.class_name} of {law.path.name}."""\n\n'
        "from pendulum3d.fmus.user_controller import UserLawSlave, law_parameters\n\n\n"
        f"class {law.class_name}(UserLawSlave):\n"
        f"    description = {f'control law {law.class_name} of {law.path.name}'!r}\n"
        f"    law_file = {law.path.name!r}\n"
        f"    law_class = {law.class_name!r}\n"
        f"    parameters = law_parameters({law.declared!r})\n"
    )


@dataclass(frozen=True)
class _LawSource(FmuSource):
    """A law's FMU: its generated shell in ``shell_folder``, the user's file in resources."""

    shell_folder: Path = Path()
    fmu_file: str = ""

    @property
    def folder(self) -> Path:
        return self.shell_folder

    @property
    def file_name(self) -> str:
        return self.fmu_file


def build_law(law: UserLaw, fmu_dir: Path | str | None = None) -> Path:
    """Build the law's FMU into ``fmu_dir`` (default: as ``cosim build``) unless up to date.

    The file is ``<Class>-<8 hex digits of the file's path>.fmu``: two laws of one class
    name in different files are two FMUs.

    Returns
    -------
    pathlib.Path
        The FMU.
    """
    text = law.path.read_text()
    packages = tuple(sorted(set(_PACKAGE_IMPORT.findall(text))))
    tag = hashlib.sha256(str(law.path).encode()).hexdigest()[:8]
    with tempfile.TemporaryDirectory(prefix="law-shell-") as folder:
        shell = f"pendulum3d_user_law_{law.class_name}.py"
        (Path(folder) / shell).write_text(shell_text(law))
        source = _LawSource(
            law.class_name,
            shell,
            packages,
            glue=(*GLUE_FILES, Path(user_controller.__file__).name),
            resource_files=((law.path, f"{LAW_FOLDER}/{law.path.name}"),),
            shell_folder=Path(folder),
            fmu_file=f"{law.class_name}-{tag}.fmu",
        )
        path, _ = build_source(source, fmu_dir, force=False)
    return path
