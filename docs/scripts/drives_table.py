"""The tables of docs/drives.md from the case tables of the two drive studies.

Run from the source root (not imported by the package), after the studies::

    cosim sweep studies/drives.yaml --out results/study-drives
    cosim sweep studies/drives_tracking.yaml --out results/study-drives_tracking
    python docs/scripts/drives_table.py results/study-drives results/study-drives_tracking
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

DRIVES = ("identified", "stepper", "servo")
#: The circles of drives_tracking.yaml by (omega, omega_rate).
CIRCLES = {(2.0, 0.0): "circle_ramp", (0.5, 0.01): "varying", (0.5, 0.0): "slow"}


def _rows(folder: Path) -> list[dict]:
    """The cases of a study folder: the case's drive, reference, controller, status and
    its whole metrics.json (``cases.jsonl``, which holds also the metrics the study's
    ``metrics:`` leaves out of ``cases.csv``)."""
    rows = []
    with open(folder / "cases.jsonl") as file:
        for line in file:
            case = json.loads(line)
            rows.append(
                {
                    **(case["metrics"] or {}),
                    "controller": case["controller"],
                    "status": case["status"],
                    "plant.drive": case["values"]["plant.drive"],
                    "reference": case["scenario"]["reference"],
                }
            )
    return rows


def _number(row: dict, key: str, scale: float = 1.0, digits: int = 3) -> str:
    if row["status"] == "fell":
        return "fell"
    value = row.get(key)
    return "" if value is None else f"{float(value) * scale:.{digits}g}"


def regulation_table(folder: Path) -> str:
    """Per regulator and drive: the last 5 s RMS of the angles, their part above 10 Hz,
    the cart's jerk, the peak angle, the steps lost."""
    lines = [
        "| controller | drive | max psi [deg] | RMS psi [mdeg] | RMS vartheta [mdeg] "
        "| psi > 10 Hz [mdeg] | vartheta > 10 Hz [mdeg] | RMS jerk [m/s^3] | lost steps |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in _rows(folder):
        lines.append(
            f"| {row['controller']} | {row['plant.drive']} "
            f"| {_number(row, 'max_abs_psi_deg')} "
            f"| {_number(row, 'rms_psi_window_deg', 1e3)} "
            f"| {_number(row, 'rms_vartheta_window_deg', 1e3)} "
            f"| {_number(row, 'rms_psi_above_10Hz_window_deg', 1e3)} "
            f"| {_number(row, 'rms_vartheta_above_10Hz_window_deg', 1e3)} "
            f"| {_number(row, 'rms_cart_jerk_window_m_s3')} "
            f"| {_number(row, 'lost_steps', digits=6)} |"
        )
    return "\n".join(lines)


def tracking_table(folder: Path) -> str:
    """Per tracker and drive: the RMS tracking error after 30 s on each circle [mm]; on
    circle_ramp the RMS of psi and its part above 10 Hz [mdeg]; the cart's jerk on
    circle_ramp and the slow circle; the steps lost on the three."""
    table: dict[tuple[str, str], dict] = {}
    for row in _rows(folder):
        reference = row["reference"]
        circle = CIRCLES[(reference["omega"], reference["omega_rate"])]
        table.setdefault((row["controller"], row["plant.drive"]), {})[circle] = row
    lines = [
        "| controller | drive | error circle_ramp [mm] | error varying [mm] | error slow [mm] "
        "| RMS psi circle_ramp [mdeg] | psi > 10 Hz circle_ramp [mdeg] "
        "| RMS jerk circle_ramp [m/s^3] | RMS jerk slow [m/s^3] | lost steps |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (controller, drive), circles in table.items():
        lost = sum(r.get("lost_steps") or 0.0 for r in circles.values())
        lines.append(
            f"| {controller} | {drive} "
            + "".join(
                f"| {_number(circles[c], 'rms_tracking_error_window_m', 1e3)} "
                for c in ("circle_ramp", "varying", "slow")
            )
            + f"| {_number(circles['circle_ramp'], 'rms_psi_window_deg', 1e3)} "
            f"| {_number(circles['circle_ramp'], 'rms_psi_above_10Hz_window_deg', 1e3)} "
            f"| {_number(circles['circle_ramp'], 'rms_cart_jerk_window_m_s3')} "
            f"| {_number(circles['slow'], 'rms_cart_jerk_window_m_s3')} "
            f"| {lost:.0f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("regulation", type=Path, help="the folder of studies/drives.yaml")
    parser.add_argument("tracking", type=Path, help="the folder of drives_tracking.yaml")
    args = parser.parse_args()
    print(regulation_table(args.regulation))
    print()
    print(tracking_table(args.tracking))


if __name__ == "__main__":
    main()
