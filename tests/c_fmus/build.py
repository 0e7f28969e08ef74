"""Build the C test FMUs of this folder (FMI 2.0 and 3.0) with the system C compiler.

Each model is one C file (``gain.c``, ...) on the contract of ``model.h``, compiled with
``fmi2_glue.c`` or ``fmi3_glue.c`` against the FMI headers FMPy ships (``fmpy/c-code``).
The model descriptions are written from :data:`MODELS`, so that the FMI 2.0 and 3.0
variants of a model declare the same variables (or, for ``CTypes``, every scalar type of
each version).  These FMUs are not made by this package: other model identifiers and
variable names, variables of every type, declared output dependencies, default
experiments (start times other than 0, steps of 0.1 to 1 s), a file in ``resources/``,
a model that asks to end the simulation, one whose get of an output fails from a given
time on.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, tostring

import fmpy

HERE = Path(__file__).resolve().parent
HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"
#: FMI 2.0 type -> FMI 3.0 type of the same variable (FMI 3.0 names stay as they are).
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32"}
#: The one enumeration type the models use: item name -> value.
MODE_ITEMS = {"off": 1, "on": 2, "auto": 3}
#: Units the models declare, with their SI base-unit exponents.
UNITS = {
    "rad": {"rad": "1"}, "m": {"m": "1"}, "s": {"s": "1"}, "rad/s": {"rad": "1", "s": "-1"},
    "V": {"kg": "1", "m": "2", "s": "-3", "A": "-1"},
}  # fmt: skip
#: Value reference of FMI 3.0's independent variable ``time`` (never read or written).
N_TIME = 63
#: Binary folder and glue per FMI version.
PLATFORMS = {"2.0": ("linux64", "fmi2"), "3.0": ("x86_64-linux", "fmi3")}


@dataclass(frozen=True)
class Var:
    """One variable: ``depends`` names the inputs an output feeds through from."""

    name: str
    reference: int
    type: str  # FMI 2.0 name (Real, Integer, Boolean, String, Enumeration) or FMI 3.0's
    causality: str  # input, output, parameter
    start: float | int | bool | str | None = None
    unit: str = ""
    depends: tuple[str, ...] = ()


@dataclass(frozen=True)
class CModel:
    """A C model: its source, variables (``fmi3_variables``: other ones for FMI 3.0),
    FMI versions, DefaultExperiment ``(startTime, stopTime, stepSize)`` and files of its
    ``resources/`` folder (name -> text)."""

    source: str
    variables: tuple[Var, ...]
    versions: tuple[str, ...] = ("2.0", "3.0")
    experiment: tuple[float, float, float] | None = None
    resources: tuple[tuple[str, str], ...] = ()
    fmi3_variables: tuple[Var, ...] | None = None

    def variables_of(self, version: str) -> tuple[Var, ...]:
        if version == "3.0" and self.fmi3_variables is not None:
            return self.fmi3_variables
        return self.variables


def _matrix(name: str, first: int, rows: int, columns: int) -> tuple[Var, ...]:
    return tuple(
        Var(f"{name}[{i + 1},{j + 1}]", first + columns * i + j, "Real", "parameter", 0.0)
        for i in range(rows)
        for j in range(columns)
    )


_CONTROLLER_IO = tuple(
    Var(name, reference, "Real", "input", 0.0, unit)
    for reference, (name, unit) in enumerate(
        (("psi", "rad"), ("vartheta", "rad"), ("x", "m"), ("y", "m"), ("r_x", "m"), ("r_y", "m"))
    )
) + (Var("V_x", 6, "Real", "output", unit="V"), Var("V_y", 7, "Real", "output", unit="V"))


def _feedthrough(types: tuple[tuple[str, object], ...]) -> tuple[Var, ...]:
    """``u_<type>`` inputs (value references 0 ...) and ``y_<type>`` outputs (+ 20) of
    ``types`` ((type, start) in the value-reference order of types.c)."""
    inputs = tuple(
        Var(f"u_{t.lower()}", reference, t, "input", start)
        for reference, (t, start) in enumerate(types)
        if t is not None
    )
    outputs = tuple(
        Var(f"y_{v.type.lower()}", v.reference + 20, v.type, "output", depends=(v.name,))
        for v in inputs
    )
    return inputs + outputs


#: types.c's inputs by value reference: FMI 2.0's types, then FMI 3.0's others.
_TYPES_2 = (("Real", 1.25), ("Integer", -7), ("Boolean", True), ("Enumeration", 2),
            ("String", "start"))  # fmt: skip
_TYPES_3 = (
    ("Float64", 1.25), ("Int32", -7), ("Boolean", True), ("Enumeration", 2), ("String", "start"),
    ("Float32", 0.5), ("Int8", -100), ("UInt8", 200), ("Int16", -30000), ("UInt16", 60000),
    ("UInt32", 4000000000), ("Int64", -9000000000), ("UInt64", 18000000000),
)  # fmt: skip

#: Model name (FMI 2.0 model identifier; FMI 3.0 adds ``3``) -> its C source and variables.
MODELS = {
    "CGain": CModel(
        "gain.c",
        (
            Var("u", 0, "Real", "input", 0.0),
            Var("y", 1, "Real", "output", depends=("u",)),
            Var("k", 2, "Real", "parameter", 1.0),
            Var("n_in", 3, "Integer", "input", 0),
            Var("n_out", 4, "Integer", "output", depends=("n_in",)),
            Var("n_gain", 5, "Integer", "parameter", 1),
            Var("b_in", 6, "Boolean", "input", False),
            Var("b_out", 7, "Boolean", "output", depends=("b_in",)),
        ),
    ),
    "CIntegrator": CModel(
        "integrator.c",
        (
            Var("u", 0, "Real", "input", 0.0),
            Var("y", 1, "Real", "output"),
            Var("y0", 2, "Real", "parameter", 0.0),
        ),
    ),
    "CLag": CModel(
        "lag.c",
        (
            Var("u", 0, "Real", "input", 0.0),
            Var("y", 1, "Real", "output"),
            Var("T", 2, "Real", "parameter", 1.0, "s"),
            Var("y0", 3, "Real", "parameter", 0.0),
        ),
    ),
    "CSine": CModel(
        "sine.c",
        (
            Var("y", 0, "Real", "output"),
            Var("amplitude", 1, "Real", "parameter", 1.0),
            Var("omega", 2, "Real", "parameter", 1.0, "rad/s"),
            Var("phase", 3, "Real", "parameter", 0.0, "rad"),
            Var("offset", 4, "Real", "parameter", 0.0),
            Var("count", 5, "Integer", "output"),
            Var("odd", 6, "Boolean", "output"),
        ),
    ),
    "CStateFeedback": CModel(
        "state_feedback.c",
        _CONTROLLER_IO + _matrix("K", 8, 2, 8) + _matrix("L", 24, 8, 4),
        versions=("2.0",),
    ),
    # The models below are written as FMI's own test models are: each declares how it is
    # meant to run (DefaultExperiment), and no importer's step or start time is assumed.
    "CDecay": CModel(
        "decay.c",
        (
            Var("x", 0, "Real", "output"),
            Var("k", 1, "Real", "parameter", 1.0),
            Var("x0", 2, "Real", "parameter", 1.0),
            Var("clock", 3, "Real", "output", unit="s"),
        ),
        experiment=(0.5, 3.0, 0.1),
    ),
    "CCounter": CModel(
        "counter.c",
        (
            Var("count", 0, "Integer", "output"),
            Var("y", 1, "Real", "output"),
            Var("limit", 2, "Integer", "parameter", 5),
            Var("step_height", 3, "Real", "parameter", 0.5),
            Var("label", 4, "String", "output"),
        ),
        experiment=(0.0, 2.0, 0.2),
    ),
    "CTypes": CModel(
        "types.c",
        _feedthrough(_TYPES_2),
        fmi3_variables=_feedthrough(_TYPES_3),
        experiment=(0.0, 3.0, 1.0),
    ),  # fmt: skip
    "CTable": CModel(
        "table.c",
        (Var("y", 0, "Real", "output"), Var("n", 1, "Integer", "output")),
        experiment=(0.0, 5.0, 1.0),
        resources=(("table.txt", "0.5\n1.5\n-2.25\n4e-3\n"),),
    ),
    "CBall": CModel(
        "ball.c",
        (
            Var("h", 0, "Real", "output", unit="m"),
            Var("v", 1, "Real", "output"),
            Var("g", 2, "Real", "parameter", 9.81),
            Var("e", 3, "Real", "parameter", 0.7),
            Var("h0", 4, "Real", "parameter", 1.0, "m"),
            Var("v_min", 5, "Real", "parameter", 0.1),
            Var("bounces", 6, "Integer", "output"),
        ),
        experiment=(0.0, 3.0, 0.1),
    ),
    "CUnreadable": CModel(
        "unreadable.c",
        (
            Var("y", 0, "Real", "output", unit="s"),
            Var("ticks", 1, "Integer", "output"),
            Var("refused", 2, "Integer", "parameter", -1),
            Var("from", 3, "Real", "parameter", 0.0, "s"),
            Var("label", 4, "String", "output"),
        ),
        experiment=(0.0, 1.0, 0.2),
    ),
    "CSleep": CModel(
        "sleep.c",
        (
            Var("y", 0, "Real", "output"),
            Var("work", 1, "Real", "parameter", 0.0, "s"),
            Var("from", 2, "Real", "parameter", 0.0, "s"),
            Var("until", 3, "Real", "parameter", 1e300, "s"),
        ),
        versions=("2.0",),
    ),
}


def model_identifier(name: str, version: str) -> str:
    return name if version == "2.0" else f"{name}3"


def _units(root: Element, model: CModel) -> None:
    used = sorted({v.unit for v in model.variables if v.unit})
    if used:
        definitions = SubElement(root, "UnitDefinitions")
        for unit in used:
            SubElement(SubElement(definitions, "Unit", name=unit), "BaseUnit", UNITS[unit])


def _start(variable: Var) -> str:
    if variable.type == "Boolean":
        return "true" if variable.start else "false"
    if variable.type == "String":
        return variable.start
    return repr(variable.start)


def _mode_type(root: Element, variables: tuple[Var, ...], version: str) -> None:
    """The enumeration type ``Mode`` (:data:`MODE_ITEMS`) if a variable is an Enumeration."""
    if not any(v.type == "Enumeration" for v in variables):
        return
    definitions = SubElement(root, "TypeDefinitions")
    if version == "2.0":
        listing = SubElement(SubElement(definitions, "SimpleType", name="Mode"), "Enumeration")
    else:
        listing = SubElement(definitions, "EnumerationType", name="Mode")
    for name, value in MODE_ITEMS.items():
        SubElement(listing, "Item", name=name, value=str(value))


def model_description(name: str, model: CModel, version: str) -> bytes:
    """modelDescription.xml of ``name`` for FMI ``version`` ("2.0" or "3.0")."""
    identifier = model_identifier(name, version)
    token = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"pendulum3d-tests/{identifier}")) + "}"
    variables = model.variables_of(version)
    root = Element("fmiModelDescription", fmiVersion=version, modelName=identifier)
    root.set("guid" if version == "2.0" else "instantiationToken", token)
    root.set("generationTool", "tests/c_fmus/build.py")
    SubElement(
        root, "CoSimulation", modelIdentifier=identifier,
        canHandleVariableCommunicationStepSize="true",
    )  # fmt: skip
    _units(root, model)
    _mode_type(root, variables, version)
    if model.experiment is not None:
        start, stop, step = model.experiment
        SubElement(root, "DefaultExperiment", startTime=repr(start), stopTime=repr(stop),
                   stepSize=repr(step))  # fmt: skip
    listing = SubElement(root, "ModelVariables")
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    reference = {v.name: v.reference for v in variables}
    for variable in variables:
        variability = "fixed" if variable.causality == "parameter" else None
        if variable.causality != "parameter" and variable.type != "Real":
            variability = "discrete"
        attributes = {
            "name": variable.name,
            "valueReference": str(variable.reference),
            "causality": variable.causality,
        }
        if variability:
            attributes["variability"] = variability
        typed = {}
        if variable.start is not None and not (variable.type == "String" and version == "3.0"):
            typed["start"] = _start(variable)
        if variable.unit:
            typed["unit"] = variable.unit
        if variable.type == "Enumeration":
            typed["declaredType"] = "Mode"
        if variable.causality == "parameter":
            attributes["initial"] = "exact"
        if version == "2.0":
            scalar = SubElement(listing, "ScalarVariable", attributes)
            SubElement(scalar, variable.type, typed)
        else:
            element = SubElement(
                listing, FMI3_TYPES.get(variable.type, variable.type), {**attributes, **typed}
            )
            if variable.type == "String" and variable.start is not None:
                SubElement(element, "Start", value=variable.start)  # FMI 3.0: an element
    if version == "3.0":
        SubElement(
            listing, "Float64", name="time", valueReference=str(N_TIME), causality="independent"
        )
    structure = SubElement(root, "ModelStructure")
    outputs = [v for v in variables if v.causality == "output"]
    if version == "2.0":
        for group in ("Outputs", "InitialUnknowns"):
            section = SubElement(structure, group)
            for variable in outputs:
                dependencies = " ".join(str(index[d]) for d in variable.depends)
                SubElement(section, "Unknown", index=str(index[variable.name]),
                           dependencies=dependencies)  # fmt: skip
    else:
        for group in ("Output", "InitialUnknown"):
            for variable in outputs:
                dependencies = " ".join(str(reference[d]) for d in variable.depends)
                SubElement(structure, group, valueReference=str(variable.reference),
                           dependencies=dependencies)  # fmt: skip
    return tostring(root, encoding="UTF-8", xml_declaration=True)


def build_fmu(name: str, version: str, out_dir: Path, compiler: str = "cc") -> Path:
    """Model ``name`` for FMI ``version`` as ``out_dir/<identifier>.fmu``: a copy of the
    one :func:`cached` compiled."""
    identifier = model_identifier(name, version)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{identifier}.fmu"
    shutil.copyfile(cached([(name, version)], compiler)[identifier], fmu)
    return fmu


def _compile(name: str, version: str, out_dir: Path, compiler: str) -> Path:
    """Compile model ``name`` for FMI ``version`` into ``out_dir/<identifier>.fmu``."""
    model = MODELS[name]
    identifier = model_identifier(name, version)
    fmu = out_dir / f"{identifier}.fmu"
    platform, glue = PLATFORMS[version]
    staging = out_dir / f"{identifier}.staging"
    shutil.rmtree(staging, ignore_errors=True)
    binary = staging / "binaries" / platform / f"{identifier}.so"
    binary.parent.mkdir(parents=True)
    subprocess.run(
        [
            compiler, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
            "-ffp-contract=off",  # the controller's sums in Python's order, no fused multiply-add
            "-shared", "-fPIC", "-I", str(HEADERS), "-I", str(HERE),
            "-o", str(binary),
            str(HERE / f"{glue}_glue.c"), str(HERE / f"{glue}_unsupported.c"),
            str(HERE / model.source), "-lm",
        ],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    (staging / "modelDescription.xml").write_bytes(model_description(name, model, version))
    for file_name, text in model.resources:
        (staging / "resources").mkdir(exist_ok=True)
        (staging / "resources" / file_name).write_text(text)
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(staging.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(staging).as_posix())
    shutil.rmtree(staging)
    return fmu


def build_all(out_dir: Path, compiler: str = "cc") -> dict[str, Path]:
    """Every model for every FMI version it declares: model identifier -> FMU."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return {
        model_identifier(name, version): build_fmu(name, version, out_dir, compiler)
        for name, model in MODELS.items()
        for version in model.versions
    }


def sources_digest(compiler: str = "cc") -> str:
    """A digest of what a build depends on: this folder's sources, FMPy's headers, the
    compiler's name."""
    digest = hashlib.sha256(f"{compiler}\n{fmpy.__version__}\n".encode())
    for path in sorted([*HERE.glob("*.c"), *HERE.glob("*.h"), HERE / "build.py"]):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


def cached(pairs=None, compiler: str = "cc") -> dict[str, Path]:
    """The FMUs of :func:`build_all` (or of ``pairs``, (model, FMI version) tuples),
    compiled once per version of the sources (:func:`sources_digest`) into the temporary
    folder and reused by every later test process (a mutation run starts one per mutant;
    the folder stays, as a compiler's cache does). Each FMU is built in a folder of its
    own and moved into place whole, so processes that build at once never read half an
    archive."""
    if pairs is None:
        pairs = [(name, version) for name, model in MODELS.items() for version in model.versions]
    folder = Path(tempfile.gettempdir()) / f"pendulum3d-c-fmus-{sources_digest(compiler)}"
    folder.mkdir(parents=True, exist_ok=True)
    built = {}
    for name, version in pairs:
        target = folder / f"{model_identifier(name, version)}.fmu"
        if not target.is_file():
            scratch = Path(tempfile.mkdtemp(dir=folder))
            try:
                os.replace(_compile(name, version, scratch, compiler), target)
            finally:
                shutil.rmtree(scratch, ignore_errors=True)
        built[model_identifier(name, version)] = target
    return built
