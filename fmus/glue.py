"""Shared FMI glue for every FMU of this package: declarative variables on top of pythonfmu.

A model's FMU shell subclasses :class:`ModelSlave`, lists its interface once in
``variables`` and implements ``do_step`` by calling the pure model code.  This module is
bundled into every FMU (with an empty ``cosim/__init__.py``), so it imports nothing but
the standard library and pythonfmu.

What the glue adds to pythonfmu:

* units on every Real variable and the matching ``<UnitDefinitions>``;
* Boolean parameters (a ``bool`` start value), beside Real and String variables;
* ``<InitialUnknowns>`` listing every output, which pythonfmu leaves out although FMI 2.0
  requires it for outputs whose ``initial`` is ``calculated``;
* matrix parameters ``K[i,j]`` following the structured naming convention;
* start values of parameters read from ``resources/parameters.json``, which the build
  writes with the designed gains (so the FMU needs no design library at run time);
* ``get_real``/``set_real`` without per-call type checks, each distinct list of value
  references compiled once into plain attribute accesses (they run at every 1 ms step).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from keyword import iskeyword
from pathlib import Path
from typing import ClassVar
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String
from pythonfmu.enums import Fmi2Status

#: SI base-unit exponents of every unit used by the FMUs (FMI 2.0 ``<BaseUnit>``).
UNITS: dict[str, dict[str, int]] = {
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m2": {"m": 2},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "Hz": {"s": -1},
    "A": {"A": 1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "m/(V.s)": {"kg": -1, "m": -1, "s": 2, "A": 1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "px": {},
    "1": {},
}

PARAMETERS_FILE = "parameters.json"
#: How a String parameter's allowed values follow its description, ``"kind (one of: a, b)"``;
#: importers (the scenario loader) read them back from the model description.
CHOICES_MARK = " (one of: "

#: Most distinct value-reference lists compiled per slave (an importer uses a handful).
MAX_COMPILED_ACCESSORS = 256


@dataclass(frozen=True)
class Variable:
    """One scalar FMU variable.

    Parameters
    ----------
    name : str
        FMI name, e.g. ``"psi"`` or ``"K[1,3]"``.
    causality : {"input", "output", "parameter", "local"}
    start : float, str or bool
        Start value (inputs, parameters); outputs have ``initial="calculated"``.  Its
        type gives the FMI type: ``float`` Real, ``str`` String, ``bool`` Boolean.
    unit : str
        Key of :data:`UNITS` (``""`` for none).
    description : str
        Free text shown by importing tools; cite the thesis equation where there is one.
    variability : str, optional
        FMI variability; defaults to ``fixed`` for parameters, ``continuous`` otherwise.
    minimum, maximum : float, optional
        Allowed range (FMI ``min``/``max``); scenario files are checked against it.
    choices : tuple of str, optional
        Allowed values of a String parameter.
    """

    name: str
    causality: str
    start: float | str | bool = 0.0
    unit: str = ""
    description: str = ""
    variability: str | None = None
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()

    @property
    def attribute(self) -> str:
        """Python attribute that holds the value (``K[1,3]`` is held by ``K``)."""
        return self.name.split("[", 1)[0]


def variable_kind(variable: Variable) -> type[Real] | type[String] | type[Boolean]:
    """The pythonfmu variable type of ``variable``, from the type of its start value."""
    if isinstance(variable.start, bool):
        return Boolean
    return String if isinstance(variable.start, str) else Real


def matrix_parameter(
    name: str, shape: tuple[int, int], unit: str = "", description: str = ""
) -> tuple[Variable, ...]:
    """Declare the elements ``name[i,j]`` (1-based, row-major) of a matrix parameter.

    Parameters
    ----------
    name : str
        Matrix name, e.g. ``"K"``.
    shape : tuple of int
        ``(rows, columns)``.

    Returns
    -------
    tuple of Variable
        ``rows * columns`` parameters; the slave holds them as ``self.<name>``, a list of
        row lists of float.
    """
    rows, columns = shape
    return tuple(
        Variable(f"{name}[{i + 1},{j + 1}]", "parameter", 0.0, unit, description)
        for i in range(rows)
        for j in range(columns)
    )


class ParametersFrom:
    """Declares FMU parameters whose start values are the fields of a model's parameters.

    Parameters
    ----------
    defaults : object
        The pure model's parameter dataclass with its defaults (``PendulumParameters()``).

    Examples
    --------
    >>> parameter = ParametersFrom(PendulumParameters())   # doctest: +SKIP
    >>> parameter("l", "m", "pendulum length (4.2.1.5)", minimum=1e-3)   # doctest: +SKIP
    """

    def __init__(self, defaults):
        self.defaults = defaults

    def __call__(
        self,
        name: str,
        unit: str,
        description: str,
        minimum: float | None = None,
        maximum: float | None = None,
        choices: tuple[str, ...] = (),
        bound: float | None = None,
    ) -> Variable:
        """The parameter ``name`` with the model's default; ``bound`` means +-bound."""
        if bound is not None:
            minimum, maximum = -bound, bound
        return Variable(
            name, "parameter", getattr(self.defaults, name), unit, description,
            minimum=minimum, maximum=maximum, choices=choices,
        )  # fmt: skip


def _matrix_index(name: str) -> tuple[int, int]:
    i, j = name[name.index("[") + 1 : -1].split(",")
    return int(i) - 1, int(j) - 1


def _set_element(matrix: list[list[float]], i: int, j: int, value: float) -> None:
    matrix[i][j] = float(value)


def on_nanosecond_grid(time: float) -> float:
    """``time`` [s] rounded to whole nanoseconds, as every FMU of this package sees it.

    Importers with an integer-nanosecond clock (OSP libcosim) pass times that differ from
    ``k * h`` by about 1e-15 s, which the camera's pixel quantisation would eventually turn
    into visibly different trajectories; on the grid every importer (and the direct-call
    baseline) feeds the models the same doubles.  70 ns, a quarter of ``round(time, 9)``.
    """
    return int(time * 1e9 + 0.5) * 1e-9


def _on_grid(do_step):
    """Wrap a slave's ``do_step`` so that it sees the communication point and step size on
    the nanosecond grid (:func:`on_nanosecond_grid`); exceptions pass through.

    For pythonfmu's binary (inside :func:`_guarded`).  The package's own FMU binary
    (``cosim/csrc``) rounds the two times itself, to the same doubles, and calls the
    shell's ``do_step`` as ``fmi2_do_step_on_grid``: it reports an exception as fmi2Error
    (FMI 2.0, 2.1.3) and refuses the later steps itself.
    """

    def do_step_on_grid(self, current_time: float, step_size: float) -> bool:
        # on_nanosecond_grid inlined: a call would double its cost at every step of every FMU
        return do_step(
            self, int(current_time * 1e9 + 0.5) * 1e-9, int(step_size * 1e9 + 0.5) * 1e-9
        )

    do_step_on_grid.__wrapped__ = do_step
    return do_step_on_grid


def _guarded(do_step):
    """Wrap ``do_step`` (on the grid) so that no Python exception reaches pythonfmu's binary.

    pythonfmu 0.7's binary (the build's fallback without a C compiler) maps what
    ``do_step`` returns to fmi2OK (true) or fmi2Discard (false) and nothing else; an
    exception that escapes becomes fmi2Fatal only after the binary has released the slave's
    Python objects, which crashes the importing process at a later call or garbage
    collection.  So the wrapper logs the exception with status fmi2Error, returns false
    (fmi2Discard), and refuses every later step of the instance the same way: an importer
    that retries, as fmi2Discard allows, gets no result computed from a broken state.
    """

    def guarded_do_step(self, current_time: float, step_size: float) -> bool:
        try:
            return do_step(self, current_time, step_size)
        except Exception as error:  # noqa: BLE001 - every failure becomes an FMI error
            current_time = on_nanosecond_grid(current_time)
            self.log(
                f"doStep at t = {current_time:.6g} s failed: {type(error).__name__}: {error}",
                Fmi2Status.error,
            )
            failed_at = current_time

            def refuse(current_time: float, step_size: float) -> bool:
                self.log(
                    f"doStep at t = {current_time:.6g} s refused: the step at "
                    f"t = {failed_at:.6g} s failed",
                    Fmi2Status.error,
                )
                return False

            self.do_step = refuse  # an instance attribute: pythonfmu calls it from now on
            return False

    guarded_do_step.__wrapped__ = do_step
    return guarded_do_step


class ModelSlave(Fmi2Slave):
    """Base class of every FMU shell: declares ``variables`` and keeps pythonfmu details here.

    Subclasses set the class attributes ``variables``, ``description`` and implement
    ``do_step``.  Values live as plain attributes (``self.psi``) or, for matrix parameters,
    as ``self.K[i][j]``.
    """

    variables: ClassVar[tuple[Variable, ...]] = ()
    author = "pendulum3d-cosim contributors"
    license = "MIT"
    version = "0.1.0"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "do_step" in cls.__dict__:
            cls.fmi2_do_step_on_grid = cls.__dict__["do_step"]
            cls.do_step = _guarded(_on_grid(cls.fmi2_do_step_on_grid))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._real_getters: list = []
        self._real_setters: list = []
        self._real_attributes: list = []  # plain attribute name per value reference, or None
        self._readers: dict[tuple[int, ...], Callable] = {}  # compiled get_real per key
        self._writers: dict[tuple[int, ...], Callable] = {}  # compiled set_real per key
        self._units: dict[int, str] = {}
        self._declared: dict[int, Variable] = {}
        self._declare_storage()
        for variable in self.variables:
            self._register(variable)
        self._load_baked_parameters()

    # -- declaration -------------------------------------------------------------------
    def _declare_storage(self) -> None:
        shapes: dict[str, tuple[int, int]] = {}
        for variable in self.variables:
            if "[" in variable.name:
                i, j = _matrix_index(variable.name)
                rows, columns = shapes.get(variable.attribute, (0, 0))
                shapes[variable.attribute] = (max(rows, i + 1), max(columns, j + 1))
            else:
                setattr(self, variable.name, variable.start)
        for name, (rows, columns) in shapes.items():
            setattr(self, name, [[0.0] * columns for _ in range(rows)])
        for variable in self.variables:
            if "[" in variable.name:
                i, j = _matrix_index(variable.name)
                getattr(self, variable.attribute)[i][j] = float(variable.start)

    def _register(self, variable: Variable) -> None:
        causality = Fmi2Causality[variable.causality]
        if variable.variability is not None:
            variability = Fmi2Variability[variable.variability]
        elif causality == Fmi2Causality.parameter:
            variability = Fmi2Variability.fixed
        elif isinstance(variable.start, str | bool):
            variability = Fmi2Variability.discrete
        else:
            variability = Fmi2Variability.continuous
        initial = Fmi2Initial.calculated if causality == Fmi2Causality.output else None
        if "[" in variable.name:
            matrix = getattr(self, variable.attribute)
            i, j = _matrix_index(variable.name)
            getter = partial(list.__getitem__, matrix[i], j)
            setter = partial(_set_element, matrix, i, j)
        else:
            getter = partial(getattr, self, variable.name)
            setter = partial(setattr, self, variable.name)
        kind = variable_kind(variable)
        description = variable.description
        if variable.choices:
            description = f"{description}{CHOICES_MARK}{', '.join(variable.choices)})".strip()
        fmi_variable = kind(
            variable.name,
            causality=causality,
            variability=variability,
            initial=initial,
            description=description or None,
            getter=getter,
            setter=setter,
        )
        self.register_variable(fmi_variable)
        self._declared[fmi_variable.value_reference] = variable
        if kind is Real:
            reference = fmi_variable.value_reference
            while len(self._real_getters) <= reference:
                self._real_getters.append(None)
                self._real_setters.append(None)
                self._real_attributes.append(None)
            self._real_getters[reference] = getter
            self._real_setters[reference] = setter
            name = variable.name
            if name.isidentifier() and not iskeyword(name) and not hasattr(type(self), name):
                self._real_attributes[reference] = name  # a plain instance attribute
            if variable.unit:
                self._units[reference] = variable.unit

    def _load_baked_parameters(self) -> None:
        """Apply the start values the build baked into ``resources/parameters.json``."""
        if not self.resources:
            return
        path = Path(self.resources) / PARAMETERS_FILE
        if not path.is_file():
            return
        baked = json.loads(path.read_text())
        by_name = {variable.name: variable for variable in self.vars.values()}
        for name, value in baked.items():
            if name in by_name:
                by_name[name].setter(value)

    def matrix(self, name: str) -> list[list[float]]:
        """Return matrix parameter ``name`` as a list of row lists (a copy)."""
        return [list(row) for row in getattr(self, name)]

    # -- hot path: no per-call type checks ------------------------------------------------
    # An importer reads and writes the same value references at every step, so each
    # distinct tuple of them is compiled once into a function of plain attribute accesses
    # (``return [self.x, self.y]``, ``self.V_x, self.V_y = values``), as dataclasses
    # generate ``__init__``: 0.15 instead of 0.53 us for the plant's 11 outputs, 0.15
    # instead of 0.66 us for a controller's 6 inputs (docs/performance.md).
    def get_real(self, vrs):
        key = tuple(vrs)
        try:
            read = self._readers[key]
        except KeyError:
            read = self._compile_accessor(key, self._readers, "read")
        return read(self)

    def set_real(self, vrs, values):
        key = tuple(vrs)
        try:
            write = self._writers[key]
        except KeyError:
            write = self._compile_accessor(key, self._writers, "write")
        write(self, values)

    def fmi2_real_accessor(self, vrs: tuple[int, ...], write: bool) -> Callable | None:
        """The compiled function that :meth:`get_real` (``read(self) -> list``) or
        :meth:`set_real` (``write(self, values)``, ``write`` true) calls for ``vrs``.

        The package's FMU binary (``cosim/csrc``) asks for it once per array of value
        references and then calls it itself, without the two method calls; None where a
        subclass reads or writes otherwise (the binary then calls its methods).
        """
        if write:
            if type(self).set_real is not ModelSlave.set_real:
                return None
            return self._writers.get(vrs) or self._compile_accessor(vrs, self._writers, "write")
        if type(self).get_real is not ModelSlave.get_real:
            return None
        return self._readers.get(vrs) or self._compile_accessor(vrs, self._readers, "read")

    def _compile_accessor(self, key: tuple[int, ...], cache: dict, kind: str):
        """The function reading (``read(self) -> list``) or writing the Reals of ``key``.

        Plain attributes are accessed directly; a matrix element through its getter or
        setter (``_get3()``, ``_set3(value)``), bound in the function's namespace.
        """
        table = self._real_getters if kind == "read" else self._real_setters
        namespace: dict = {}
        fields, calls = [], []
        for i, vr in enumerate(key):
            if not 0 <= vr < len(table) or table[vr] is None:
                raise KeyError(f"no Real variable with value reference {vr}")
            name = self._real_attributes[vr]
            if name is not None:
                fields.append(f"self.{name}")
            elif kind == "read":
                namespace[f"_get{i}"] = table[vr]
                fields.append(f"_get{i}()")
            else:
                namespace[f"_set{i}"] = table[vr]
                fields.append(f"_value{i}")
                calls.append(f"    _set{i}(_value{i})\n")
        if kind == "read":
            source = f"def read(self):\n    return [{', '.join(fields)}]\n"
        elif key:  # tuple unpacking also checks that len(values) == len(vrs)
            source = f"def write(self, values):\n    {', '.join(fields)}, = values\n"
            source += "".join(calls)
        else:
            source = "def write(self, values):\n    pass\n"
        exec(source, namespace)  # only checked identifiers (_register) and indices
        accessor = namespace[kind]
        if len(cache) < MAX_COMPILED_ACCESSORS:
            cache[key] = accessor
        return accessor

    # -- model description ----------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        root = super().to_xml(model_options or {})
        used_units = sorted(set(self._units.values()))
        if used_units:
            position = list(root).index(root.find("CoSimulation")) + 1
            definitions = Element("UnitDefinitions")
            for unit in used_units:
                unit_node = SubElement(definitions, "Unit", name=unit)
                exponents = {k: str(v) for k, v in UNITS[unit].items()}
                SubElement(unit_node, "BaseUnit", exponents)
            root.insert(position, definitions)
        for node in root.find("ModelVariables"):
            reference = int(node.get("valueReference"))
            real = node.find("Real")
            if real is None:
                continue
            if reference in self._units:
                real.set("unit", self._units[reference])
            declared = self._declared[reference]
            if declared.minimum is not None:
                real.set("min", f"{declared.minimum:.16g}")
            if declared.maximum is not None:
                real.set("max", f"{declared.maximum:.16g}")
        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        if outputs is not None:
            initial_unknowns = SubElement(structure, "InitialUnknowns")
            for unknown in outputs:
                # values change only in do_step: no output depends directly on an input
                # (a missing attribute would say "on every input": an algebraic loop)
                unknown.set("dependencies", "")
                SubElement(initial_unknowns, "Unknown", index=unknown.get("index"))
        return root
