"""``cosim check [FMU ...]``: FMI 2.0 compliance and smoke runs in two importers."""

from __future__ import annotations

import sys
from pathlib import Path

from pendulum3d.cosim.commands import EXIT_BAD_INPUT, EXIT_FAILED


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "check",
        help="validate FMUs (fmpy, FMI XSD, semantic rules) and smoke-run them in two importers",
        description=(
            "For each FMU (default: every FMU in fmus/, and every FMU we ship must be there): "
            "validate modelDescription.xml with fmpy and with fmu-manipulation-toolbox's FMI 2.0 "
            "XSD and semantic checks, then load, instantiate, step and terminate it in our "
            "master and in OSP libcosim, each in a fresh process. Prints a table; exits 1 if "
            "any check fails, 2 on bad input (a file that is not an FMU)."
        ),
    )
    parser.add_argument("fmus", nargs="*", type=Path, metavar="FMU", help=".fmu files to check")
    parser.add_argument(
        "--only",
        action="append",
        metavar="CHECK",
        help="run only this check (repeatable): fmpy, xsd, semantic, master, libcosim",
    )
    parser.add_argument(
        "--write-references",
        action="store_true",
        help="rebuild what is stale and rewrite fmus/<id>/<id>_ref.csv of every FMU",
    )
    parser.set_defaults(main=main)


def main(args) -> int:
    from pendulum3d.cosim.build import default_fmu_dir
    from pendulum3d.cosim.check import (
        CHECKS,
        FmuCheck,
        FmuInputError,
        check_fmu,
        format_table,
        require_fmu,
    )
    from pendulum3d.fmus.catalogue import FMUS

    if args.write_references:
        from pendulum3d.cosim.build import build_all
        from pendulum3d.cosim.check import write_reference_result

        changed = 0
        for identifier, fmu in build_all().items():
            path, changes = write_reference_result(identifier, fmu)
            changed += bool(changes)
            print(f"{path}: {'unchanged' if not changes else changes[0]}")
            for line in changes[1:]:
                print(f"    {line}")
        print(f"{changed} of {len(FMUS)} reference results changed")
        return 0
    checks = CHECKS
    if args.only:
        unknown = sorted(set(args.only) - set(CHECKS))
        if unknown:
            print(
                f"cosim check: error: --only {unknown[0]}: allowed {', '.join(CHECKS)}",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        checks = tuple(name for name in CHECKS if name in args.only)
    missing: list[FmuCheck] = []
    paths = list(args.fmus)
    if not paths:
        folder = default_fmu_dir()
        paths = sorted(folder.glob("*.fmu"))
        for identifier in FMUS:
            expected = folder / f"{identifier}.fmu"
            if expected not in paths:
                missing.append(
                    FmuCheck(expected, {name: ["missing (run `cosim build`)"] for name in checks})
                )
    for path in paths:
        try:
            require_fmu(path)
        except FmuInputError as error:
            print(f"cosim check: error: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
    results = []
    for path in paths:
        print(f"checking {path} ...", file=sys.stderr, flush=True)
        results.append(check_fmu(path, checks))
    results += missing
    print(format_table(results, checks))
    return 0 if results and all(result.passed for result in results) else EXIT_FAILED
