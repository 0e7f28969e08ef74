"""``python -m tests.golden [--write]``: rerun every golden case and print what changed."""

from __future__ import annotations

import argparse
import json
import sys

from tests.golden import (
    GOLDEN_CONTROLLERS,
    GOLDEN_FILE,
    GOLDEN_SCENARIOS,
    case_key,
    differences,
    library_versions,
    load,
    run_case,
    version_differences,
)


def main() -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.golden", description=__doc__)
    parser.add_argument("--write", action="store_true", help="rewrite the golden file")
    args = parser.parse_args()
    recorded = load() if GOLDEN_FILE.is_file() else {"versions": {}, "cases": {}}
    golden = recorded["cases"]
    for line in version_differences(recorded["versions"]):
        print(f"recorded with other versions: {line}")
    fresh, changed = {}, 0
    for scenario in GOLDEN_SCENARIOS:
        for controller in GOLDEN_CONTROLLERS:
            key = case_key(scenario, controller)
            fresh[key] = run_case(scenario, controller)
            lines = ["new case"] if key not in golden else differences(golden[key], fresh[key])
            changed += bool(lines)
            print(f"{key}: {'unchanged' if not lines else lines[0]}")
            for line in lines[1:]:
                print(f"    {line}")
    print(f"{changed} of {len(fresh)} cases changed")
    if args.write:
        document = {"versions": library_versions(), "cases": fresh}
        GOLDEN_FILE.write_text(json.dumps(document, indent=0, sort_keys=True) + "\n")
        print(f"wrote {GOLDEN_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
