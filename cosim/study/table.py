"""The table of a study's cases: ``cases.csv`` and its JSON-lines copy ``cases.jsonl``.

Each finished case is appended to both at once and flushed to disk, so a study that is
killed leaves valid tables of what it finished.  ``cases.csv`` has one row per case:
``case_id``, a column per varied and sampled key path (named as in the study file),
``controller``, ``status`` (``ok``, ``fell``, ``timeout``, ``error``; ``interrupted``
for a case running when the study was stopped, until ``--resume`` runs it), the metrics under
their metrics.json names, ``wall_time_s`` (the case's wall time on its worker) and
``message`` (why a run stopped).  ``cases.jsonl`` holds the same per case with the whole
metrics.json and the case's scenario document.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

from pendulum3d.cosim.results import OutputError

CSV = "cases.csv"
JSONL = "cases.jsonl"
#: Marks a folder a study wrote (a folder holding other files is refused).
MARKER = ".cosim-study"
STATUSES = ("ok", "fell", "timeout", "error")
#: The status of a case a signal stopped while it ran (Ctrl-C, SIGTERM, SIGHUP): not a
#: result, and not in :data:`STATUSES` (the summary's), as ``--resume`` runs it again.
INTERRUPTED = "interrupted"


def columns(keys: list[str], metrics: list[str]) -> list[str]:
    """The header of ``cases.csv``."""
    return ["case_id", *keys, "controller", "status", *metrics, "wall_time_s", "message"]


def cell(value: Any) -> Any:
    """A value as written into a CSV cell: numbers exact, lists and mappings as JSON."""
    if value is None:
        return ""
    if isinstance(value, list | dict):
        return json.dumps(value)
    return value


def csv_row(record: dict, header: list[str]) -> list:
    """The ``cases.csv`` row of a case's record (see :meth:`CaseTable.append`)."""
    values = row_values(record)
    return [cell(values.get(name)) for name in header]


def row_values(record: dict) -> dict:
    """A case's record as the values of its ``cases.csv`` row by column, not as text."""
    return {
        **(record["metrics"] or {}),  # its wall_time_s (the loop's) gives way to the case's
        "case_id": record["case_id"],
        **record["values"],
        "controller": record["controller"],
        "status": record["status"],
        "wall_time_s": record["wall_time_s"],
        "message": record["message"],
    }


class CaseTable:
    """``cases.csv`` and ``cases.jsonl`` of a study folder, appended case by case.

    Parameters
    ----------
    folder : path
        The study folder (made if missing).
    header : list of str
        The columns (:func:`columns`).
    resume : bool
        Keep the cases already in the folder's tables (their ids are in :attr:`records`);
        otherwise the folder must hold no finished case.

    Raises
    ------
    OutputError
        The folder holds other files, another study's table, or (without ``resume``) a
        study already.
    """

    def __init__(self, folder: Path, header: list[str], resume: bool):
        self.folder, self.header = Path(folder), header
        self.records: dict[str, dict] = {}
        if self.folder.exists():
            entries = list(self.folder.iterdir()) if self.folder.is_dir() else None
            if entries is None:
                raise OutputError(
                    f"{self.folder}: exists and is not a folder; choose another --out"
                )
            if entries and not (self.folder / MARKER).is_file():
                raise OutputError(
                    f"{self.folder}: holds files that no study wrote; choose an empty or new --out"
                )
            table = self.folder / CSV
            if table.is_file() and len(table.read_text().splitlines()) > 1:  # has cases
                if not resume:
                    raise OutputError(
                        f"{self.folder}: holds a study's cases; pass --resume to run the rest "
                        "or choose another --out"
                    )
                self.records = self._read()
        self.folder.mkdir(parents=True, exist_ok=True)
        (self.folder / MARKER).write_text("written by cosim sweep\n")
        self._rewrite(list(self.records.values()))
        self._csv = open(self.folder / CSV, "a", newline="")  # noqa: SIM115 (closed in close)
        self._jsonl = open(self.folder / JSONL, "a")  # noqa: SIM115
        self._writer = csv.writer(self._csv)

    def _read(self) -> dict[str, dict]:
        """The records of the cases in both tables.

        A case cut short by a kill is dropped: :meth:`append` writes its line of
        cases.jsonl after its row of cases.csv, so that line is missing or has no end.
        """
        rows = list(csv.reader(io.StringIO((self.folder / CSV).read_text())))
        if not rows or rows[0] != self.header:
            raise OutputError(
                f"{self.folder / CSV}: its columns are not this study's; choose another --out"
            )
        in_csv = {row[0] for row in rows[1:]}
        records = {}
        path = self.folder / JSONL
        for line in path.read_text().splitlines(keepends=True) if path.is_file() else []:
            try:
                record = json.loads(line)
            except json.JSONDecodeError:  # the last line of a killed study
                continue
            if line.endswith("\n") and record["case_id"] in in_csv:
                records[record["case_id"]] = record
        return records

    def append(self, record: dict) -> None:
        """Write one finished case to both tables and flush them to disk.

        ``record``: ``case_id``, ``index``, ``controller``, ``values`` (key path -> value),
        ``status``, ``message``, ``metrics`` (metrics.json or None), ``wall_time_s``,
        ``scenario`` (the case's document).
        """
        self._writer.writerow(csv_row(record, self.header))
        self._jsonl.write(json.dumps(record) + "\n")
        for file in (self._csv, self._jsonl):
            file.flush()
            os.fsync(file.fileno())
        self.records[record["case_id"]] = record

    def finished(self, case_id: str) -> bool:
        """Whether the case has a result in the table (not missing, not ``interrupted``)."""
        record = self.records.get(case_id)
        return record is not None and record["status"] != INTERRUPTED

    def finish(self, order: list[str]) -> None:
        """Rewrite both tables with the cases in the study's order (ids in ``order`` first)."""
        self.close()
        rank = {case_id: i for i, case_id in enumerate(order)}
        records = sorted(self.records.values(), key=lambda r: rank.get(r["case_id"], len(rank)))
        self._rewrite(records)

    def _rewrite(self, records: list[dict]) -> None:
        """Replace both tables by ``records``, each file atomically."""
        text = io.StringIO()
        writer = csv.writer(text)
        writer.writerow(self.header)
        for record in records:
            writer.writerow(csv_row(record, self.header))
        lines = "".join(json.dumps(record) + "\n" for record in records)
        for name, content in ((CSV, text.getvalue()), (JSONL, lines)):
            temporary = self.folder / f".{name}.new"
            temporary.write_text(content)
            os.replace(temporary, self.folder / name)

    def close(self) -> None:
        """Close both tables (:meth:`append` has put each row on disk already)."""
        self._csv.close()
        self._jsonl.close()
