"""docs/python-api.md's walkthrough, executed as a notebook would run it.

Every ``python`` block runs in order in one namespace, in an empty working folder; a
``text`` block right after one is what that block prints, compared exactly (the numbers
are the same on every machine).  ``python -m tests.test_docs_python_api`` prints what
each block prints, to write the document.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys
from pathlib import Path

import pytest

DOCUMENT = Path(__file__).resolve().parents[1] / "docs" / "python-api.md"
BLOCK = re.compile(r"```(python|text)\n(.*?)```", re.DOTALL)


def blocks(text: str) -> list[tuple[str, str | None]]:
    """(code, its printed output or None) of each ``python`` block, in order."""
    found = BLOCK.findall(text)
    pairs = []
    for k, (kind, body) in enumerate(found):
        if kind == "python":
            following = found[k + 1] if k + 1 < len(found) else None
            pairs.append((body, following[1] if following and following[0] == "text" else None))
    return pairs


def run_blocks(pairs, folder: Path) -> list[str]:
    """What each block prints, run in ``folder``."""
    namespace: dict = {"__name__": "walkthrough"}
    printed = []
    previous = os.getcwd()
    os.chdir(folder)
    try:
        for code, _ in pairs:
            stream = io.StringIO()
            with contextlib.redirect_stdout(stream):
                exec(compile(code, str(DOCUMENT), "exec"), namespace)  # noqa: S102
            printed.append(stream.getvalue())
    finally:
        os.chdir(previous)
    return printed


@pytest.mark.slow
def test_the_walkthrough_runs_and_prints_what_it_shows(tmp_path):
    pytest.importorskip("gymnasium", reason="the walkthrough's last part needs the gym extra")
    pytest.importorskip("pandas", reason="the walkthrough shows a DataFrame (pandas extra)")
    pairs = blocks(DOCUMENT.read_text())
    assert len(pairs) >= 6 and sum(shown is not None for _, shown in pairs) >= 5
    for (code, shown), printed in zip(pairs, run_blocks(pairs, tmp_path), strict=True):
        if shown is not None:
            assert printed == shown, code
    assert (tmp_path / "results" / "circle_ramp_mpc" / "metrics.json").is_file()
    assert (tmp_path / "circle_ramp_mpc.png").stat().st_size > 10_000


if __name__ == "__main__":
    import tempfile

    import pendulum3d  # noqa: F401 - the kernels pinned before the blocks import NumPy

    with tempfile.TemporaryDirectory() as folder:
        pairs = blocks(DOCUMENT.read_text())
        for (code, _), printed in zip(pairs, run_blocks(pairs, Path(folder)), strict=True):
            sys.stdout.write(f"```python\n{code}```\n```text\n{printed}```\n\n")
