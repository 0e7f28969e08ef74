"""Time to animate the 120 s circle_ramp at 25 frames per second (3001 frames, MP4).

Run: ``python benchmarks/bench_animate.py [--results DIR] [--seconds S] [--out FILE]``.
Target: under 2 minutes for the whole run.  Without ``--results`` the scenario is run
first (not timed) into a temporary folder.  Prints the seconds to read the recording and
set up the figure, the seconds to draw and write the frames, the milliseconds per frame,
what of a frame is the camera model's rendering, the CPU seconds of this process and of
ffmpeg, the load average while it ran (the wall time depends on what else runs), and the
ratio of the whole to the run's simulated time (below 1: faster than real time).

``--frame T --frame-png FILE`` also saves the picture of the instant T (docs/figures).
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

FPS = 25.0


def main() -> None:
    from pendulum3d.cosim.animate import Scene, default_output, read_recording, write_animation

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, help="a circle_ramp results folder")
    parser.add_argument("--seconds", type=float, default=120.0, help="simulated time [s]")
    parser.add_argument("--out", type=Path, help="the animation (default: in the results)")
    parser.add_argument("--frame", type=float, help="instant of --frame-png [s]")
    parser.add_argument("--frame-png", type=Path, help="save the picture of --frame here")
    args = parser.parse_args()
    folder = args.results
    if folder is None:
        from pendulum3d.cosim.run import run_scenario

        folder = Path(tempfile.mkdtemp()) / "circle_ramp"
        run_scenario("circle_ramp", stop_time=args.seconds, out_dir=folder)
    start = time.perf_counter()
    recording = read_recording(folder, fps=FPS)
    scene = Scene([recording])
    setup = time.perf_counter() - start
    frames = len(recording.times)
    camera = time.perf_counter()
    for i in range(0, frames, 25):
        scene.camera_frame(i)
    camera = (time.perf_counter() - camera) / len(range(0, frames, 25))
    if args.frame is not None and args.frame_png is not None:
        from PIL import Image

        i = int(abs(recording.times - args.frame).argmin())
        Image.fromarray(scene.render(i)[:, :, :3].copy()).save(args.frame_png)
    out = args.out or default_output(folder)
    start, cpu = time.perf_counter(), time.process_time()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    write_animation(scene, out, FPS, None)
    drawn, cpu = time.perf_counter() - start, time.process_time() - cpu
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    ffmpeg = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime
    load = os.getloadavg()[0]
    simulated = recording.times[-1] - recording.times[0]
    print(
        f"circle_ramp {simulated:g} s at {FPS:g} fps: {frames} frames into {out.name}: "
        f"set-up {setup:.1f} s, frames {drawn:.1f} s ({1e3 * drawn / frames:.1f} ms per "
        f"frame, of which the camera model {1e3 * camera:.1f} ms), total {setup + drawn:.1f} s "
        f"= {(setup + drawn) / simulated:.2f} x the simulated time; CPU {cpu:.1f} s here, "
        f"{ffmpeg:.1f} s ffmpeg; load average {load:.1f} on {os.cpu_count()} cores"
    )


if __name__ == "__main__":
    main()
