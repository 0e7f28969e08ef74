"""``cosim animate RESULTS_DIR``: an animation of a run (the rig, the camera, the traces)."""

from __future__ import annotations

import sys
from pathlib import Path

from pendulum3d.cosim.commands import EXIT_BAD_INPUT


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "animate",
        help="animate a run: the rig in 3D, the camera's frame, the traces (MP4 or GIF)",
        description=(
            "Draw an animation of a results folder of `cosim run`: a 3D view of the inclined "
            "table with cart, rod and ball, the reference path and the cart's path so far; "
            "beside it the camera's frame at that instant (rendered again by the camera model "
            "from the recorded ball position with the scenario's seed, true and detected "
            "centre marked); below, the angles and voltages with a cursor. MP4 needs "
            "imageio-ffmpeg (the 'animate' extra); without it the default is a GIF. A run "
            "that fell ends with the fall."
        ),
    )
    parser.add_argument("results", type=Path, metavar="RESULTS_DIR", help="a `cosim run` folder")
    parser.add_argument(
        "--out",
        type=Path,
        metavar="FILE",
        help="FILE.mp4 or FILE.gif (default: RESULTS_DIR/animation.mp4, .gif without ffmpeg)",
    )
    parser.add_argument(
        "--speed", type=float, default=1.0, metavar="X", help="simulated s per s (default 1)"
    )
    parser.add_argument(
        "--fps", type=float, default=25.0, metavar="N", help="frames per second (default 25)"
    )
    parser.add_argument(
        "--from", dest="t_from", type=float, metavar="T", help="first instant [s] (default 0)"
    )
    parser.add_argument(
        "--to", dest="t_to", type=float, metavar="T", help="last instant [s] (default: the end)"
    )
    parser.set_defaults(main=main)


def main(args) -> int:
    from pendulum3d.cosim.animate import AnimationError, animate

    try:
        out = with_progress(
            f"animating {args.results}",
            lambda progress: animate(
                args.results, args.out, fps=args.fps, speed=args.speed, t_from=args.t_from,
                t_to=args.t_to, progress=progress,
            ),
        )  # fmt: skip
    except AnimationError as error:
        print(f"cosim animate: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"animation in {out}")
    return 0


def with_progress(label: str, write):
    """``write(progress)`` under a progress bar on stderr (``cosim run/compare --animate``)."""
    from pendulum3d.cosim.run import ProgressBar

    bar = ProgressBar(label, delay=1.0)
    try:
        return write(bar)
    finally:
        bar.close()


def animate_results(folder: Path) -> Path:
    """``cosim run --animate``: the default animation of a results folder, printed."""
    from pendulum3d.cosim.animate import animate

    out = with_progress(f"animating {folder}", lambda progress: animate(folder, progress=progress))
    print(f"  animation in {out}")
    return out
