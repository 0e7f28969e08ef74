"""``simulate``, ``sweep`` and ``design``: the package from Python, on the functions under
``cosim run``, ``cosim sweep`` and ``cosim design`` (the same numbers to the last bit).

The heavy imports (NumPy, the master, the FMUs) are inside the functions, so that
``import pendulum3d`` stays light.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["Run", "design", "session", "simulate", "sweep"]

#: Keys of a scenario that ``simulate`` passes to the loader as the command line does
#: (``--stop-time``, ``--algorithm``; ``--controller`` for a controller given by its id).
_COMMAND_LINE_KEYS = ("stop_time", "algorithm")


def simulate(
    scenario: str | Path | dict = "regulation",
    *,
    fmu_dir: str | Path | None = None,
    progress: Any = None,
    **keys: Any,
):
    """Run a scenario through the FMUs and the master, in memory (``cosim run``'s numbers).

    Parameters
    ----------
    scenario : str, path or dict
        A shipped scenario's name (``"circle_ramp"``), a scenario file, or its content.
    fmu_dir : path, optional
        Where our FMUs are built (default: as ``cosim run``, ``fmus/`` of the working
        folder or ``$COSIM_FMU_DIR``).
    progress : callable, optional
        ``progress(simulated_time, stop_time)``, about once per simulated second.
    **keys
        Keys of a scenario file that replace the scenario's: ``stop_time=30``,
        ``controller="mpc"`` (an id, as ``--controller``) or a ``controller`` mapping,
        ``camera={"delay": 0.016}`` (a section's keys update that section).

    Returns
    -------
    Run

    Raises
    ------
    pendulum3d.cosim.scenario.ScenarioError
        A bad scenario or key, named with its value and what is allowed.
    """
    from pendulum3d.cosim.run import run_scenario

    loaded = load(scenario, fmu_dir, **keys)
    return Run(run_scenario(loaded, fmu_dir=fmu_dir, progress=progress, write=False))


def load(scenario: str | Path | dict = "regulation", fmu_dir: str | Path | None = None, **keys):
    """The scenario resolved as :func:`simulate` runs it (``keys`` as there): a
    :class:`pendulum3d.cosim.scenario.Scenario`; ScenarioError for bad input."""
    from pendulum3d.cosim.scenario import load_scenario

    controller = keys.pop("controller", None)
    if controller is not None and not isinstance(controller, str):
        keys["controller"] = controller
        controller = None
    command_line = {key: keys.pop(key) for key in _COMMAND_LINE_KEYS if key in keys}
    if keys:
        scenario = _with_keys(scenario, keys)
    return load_scenario(scenario, controller=controller, fmu_dir=fmu_dir, **command_line)


def session(
    scenario: str | Path | dict = "regulation",
    *,
    without: tuple[str, ...] = (),
    external: tuple[str, ...] = (),
    sink: Any = None,
    fmu_dir: str | Path | None = None,
    **keys: Any,
):
    """The scenario's co-simulation, instantiated and initialised, to advance in pieces.

    Parameters
    ----------
    scenario, fmu_dir, **keys
        As for :func:`simulate`.
    without : tuple of str
        Instances taken out of the system with every connection to or from them (the
        environment of :mod:`pendulum3d.gym` takes out the ``controller``).
    external : tuple of str
        ``instance.variable``: inputs set between pieces, outputs read there
        (:class:`pendulum3d.cosim.master.Master`).
    sink : RowSink, optional
        Where the recorded rows go (default: kept, :meth:`Session.result`).

    Returns
    -------
    pendulum3d.cosim.master.Session
        At the scenario's start time; ``advance_to(t)``, ``value(name)``,
        ``set_input(name, value)``, ``result()``; a context manager that frees the FMUs.
    """
    from pendulum3d.cosim.run import our_fmus

    loaded = load(scenario, fmu_dir, **keys)
    return loop_session(loaded, our_fmus(loaded, fmu_dir), without, external, sink)


def loop_session(loaded, fmus: dict, without=(), external=(), sink=None):
    """:func:`session` of a loaded scenario (a :class:`pendulum3d.cosim.scenario.Scenario`)
    whose FMUs are built (``fmus``: model identifier -> path, as
    :func:`pendulum3d.cosim.run.our_fmus` gives them)."""
    from pendulum3d.cosim.run import loop_master
    from pendulum3d.cosim.system import assemble

    specs, connections = assemble(loaded.components, fmus, loaded.system)
    specs = [spec for spec in specs if spec.name not in without]
    connections = [
        c for c in connections
        if c.source.split(".")[0] not in without and c.target.split(".")[0] not in without
    ]  # fmt: skip
    master = loop_master(loaded, specs, connections, external=external)
    return master.session(loaded.stop_time, loaded.start_time, sink=sink)


def _with_keys(scenario: str | Path | dict, keys: dict) -> dict:
    """The scenario's content with ``keys`` applied: a mapping updates the section of that
    name, any other value replaces the key."""
    from pendulum3d.cosim.scenario.schema import read_document

    document = dict(scenario) if isinstance(scenario, dict) else read_document(scenario)
    for key, value in keys.items():
        section = document.get(key)
        if isinstance(value, dict) and isinstance(section, dict):
            document[key] = {**section, **value}
        else:
            document[key] = value
    return document


class Run:
    """A simulated run (:func:`simulate`).

    Attributes
    ----------
    metrics : dict
        What ``cosim run`` writes into metrics.json.
    columns : dict
        ``"time"`` and ``"instance.variable"`` -> 1-D float64 array, one entry per
        recorded instant (SI units: s, rad, m, V).
    stop : StopInfo or None
        Why the run ended before its stop time (None: it completed).
    scenario : Scenario
        The resolved scenario.
    """

    def __init__(self, result):
        self.result = result
        self.metrics: dict = result.metrics
        self.columns: dict = result.columns
        self.stop = result.stop
        self.scenario = result.scenario

    def __repr__(self) -> str:
        m = self.metrics
        ended = "completed" if self.stop is None else self.stop.kind
        return (
            f"<Run {m['scenario']}/{m['controller']}: {m['simulated_time_s']:g} s {ended}, "
            f"{len(self.columns)} columns x {self.columns['time'].size} rows>"
        )

    def to_dataframe(self):
        """The columns as a pandas DataFrame indexed by ``time`` (needs the ``pandas``
        extra: ``pip install 'pendulum3d-cosim[pandas]'``)."""
        try:
            import pandas
        except ImportError as error:
            raise ImportError(
                "Run.to_dataframe needs pandas: pip install 'pendulum3d-cosim[pandas]'"
            ) from error
        return pandas.DataFrame(self.columns).set_index("time")

    def plot(self):
        """The pendulum's angles (true and measured), the cart against the reference and
        the voltages over time: a matplotlib Figure of three rows."""
        import matplotlib.pyplot as plt
        import numpy as np

        c, t = self.columns, self.columns["time"]
        figure, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
        for name in ("psi", "vartheta"):
            axes[0].plot(t, np.degrees(c[f"plant.{name}"]), label=f"{name} (plant)")
            if f"camera.{name}" in c:
                axes[0].plot(t, np.degrees(c[f"camera.{name}"]), ":", label=f"{name} (camera)")
        for axis in ("x", "y"):
            axes[1].plot(t, 1e3 * c[f"plant.{axis}"], label=f"{axis}")
            axes[1].plot(t, 1e3 * c[f"reference.r_{axis}"], "--", label=f"r_{axis}")
            axes[2].plot(t, c[f"controller.V_{axis}"], label=f"V_{axis}")
        for ax, unit in zip(axes, ("angle [deg]", "position [mm]", "voltage [V]"), strict=True):
            ax.set_ylabel(unit)
            ax.legend(loc="upper right", fontsize="small")
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("time [s]")
        axes[0].set_title(f"{self.metrics['scenario']} / {self.metrics['controller']}")
        figure.tight_layout()
        return figure

    def save(self, out_dir: str | Path, plot: bool = True) -> Path:
        """Write what ``cosim run`` writes (results.csv, results.mat, metrics.json,
        scenario.yaml, the PNG plots) into ``out_dir``, swapped in whole; returns it."""
        from pendulum3d.controllers.registry import CONTROLLERS
        from pendulum3d.cosim.plots import plot_runs
        from pendulum3d.cosim.results import StagedFolder, write_csv, write_mat, write_metadata

        staged = StagedFolder(Path(out_dir), "written by pendulum3d.Run.save\n")
        try:
            write_csv(staged.path / "results.csv", self.columns)
            write_mat(staged.path / "results.mat", self.columns)
            write_metadata(staged.path, self.metrics, self.scenario.document)
            if plot and self.columns["time"].size:
                title = CONTROLLERS[self.scenario.controller_id].title
                plot_runs([(title, self.columns)], staged.path, title=self.scenario.name)
        except BaseException:
            staged.discard()
            raise
        return staged.commit()


def sweep(
    study: str | Path | dict,
    out_dir: str | Path | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    plot: bool = False,
) -> list[dict]:
    """Run a study as ``cosim sweep`` does (on Dask, its folder written) and return its
    cases table.

    Parameters
    ----------
    study : str, path or dict
        A shipped study's name (``"delay_margin"``), a study file, or its content.
    out_dir : path, optional
        The study folder (default ``results/study-<name>``).
    workers, scheduler, resume, plot :
        As ``--workers``, ``--scheduler``, ``--resume``; ``plot`` draws the PNG plots.

    Returns
    -------
    list of dict
        One row per case in the order of cases.csv, with its columns (``case_id``, the
        varied keys, ``controller``, ``status``, the metrics, ``wall_time_s``,
        ``message``), numbers as numbers.
    """
    from pendulum3d.cosim.study.spec import load_study
    from pendulum3d.cosim.study.table import columns, row_values
    from pendulum3d.cosim.sweep import run_study

    loaded = load_study(study)
    result = run_study(
        loaded, out_dir, workers=workers, scheduler=scheduler, resume=resume, progress=False,
        plot=plot,
    )  # fmt: skip
    header = columns(loaded.keys, loaded.metrics)
    rank = {case.id: k for k, case in enumerate(loaded.cases)}  # the order of cases.csv
    records = sorted(result.records, key=lambda record: rank[record["case_id"]])
    rows = [row_values(record) for record in records]
    return [{name: row.get(name) for name in header} for row in rows]


def design(controller: str, **weights: Any) -> dict:
    """The gains of a controller's design, as ``cosim design`` prints them and the build
    bakes them into its FMU (with the thesis's weights unless given).

    Parameters
    ----------
    controller : str
        A controller id (``cosim list``): ``"state_feedback"``, ``"robust_tracking"``, ...
    **weights
        Keyword arguments of its design function (``Q_diag``, ``R_diag``, ...).

    Returns
    -------
    dict
        Gain name -> NumPy array or float (``K`` of shape (2, 8), ...).

    Raises
    ------
    ValueError
        An unknown controller id; TypeError for a weight its design does not take.
    """
    from pendulum3d.controllers.registry import CONTROLLERS

    if controller not in CONTROLLERS:
        raise ValueError(f"controller {controller!r}: one of {', '.join(CONTROLLERS)}")
    return CONTROLLERS[controller].design(**weights)
