"""Score per module of the last mutmut run in a staging folder (tests/mutation.sh)."""

from __future__ import annotations

import collections
import re
import sys
from pathlib import Path


def main(stage: Path) -> None:
    counts: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for line in (stage / "results.txt").read_text().splitlines():
        match = re.match(r"\s*(\S+)\.x\S*__mutmut_\d+: (.+)$", line)
        if match:
            module = re.sub(r"\.x\S*$", "", match.group(1))
            counts[module][match.group(2).strip()] += 1
    print(f"{'module':45s} {'killed':>7s} {'survived':>9s} {'other':>6s} {'score':>6s}")
    for module, count in sorted(counts.items()):
        killed, survived = count["killed"], count["survived"]
        other = sum(count.values()) - killed - survived
        score = 100.0 * killed / max(1, killed + survived)
        print(f"{module:45s} {killed:7d} {survived:9d} {other:6d} {score:5.1f}%")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
