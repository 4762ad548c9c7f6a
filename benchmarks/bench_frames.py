"""Temperatures for a series of frames: each frame from the landings, or frame to frame.

An animation or a VTK series asks for every droplet's temperature at each of F frame
times. ``Result.temperatures_at(t)`` follows each landed droplet's cooling on the bed
from its landing to t, so F frames cost about F/2 times the last one;
``Result.temperatures_along(times)`` carries the temperatures from one frame to the next.
Times both on the `assignment` preset's recorded run (3000 droplets, 3.6 s) for the
default 91 frames and for 400, checks that they agree, and times the default VTK export
(which uses the second).

Run: python benchmarks/bench_frames.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

import robotprint as rp
from robotprint.io import export_vtk
from robotprint.runs import recording_interval


def main() -> None:
    sc = rp.load_scenario("assignment")
    result = rp.simulate(sc, record_interval=recording_interval(sc))
    result.temperatures_at(0.0)  # the bed's kernel compiled (or loaded) before the timings
    print(f"assignment: {result.count} droplets, {sc.end_time():.2f} s of run")
    for frames in (91, 400):
        times = np.linspace(0.0, sc.end_time(), frames)
        start = time.perf_counter()
        each = [result.temperatures_at(float(t))[1] for t in times]
        from_landing = time.perf_counter() - start
        start = time.perf_counter()
        along = [theta for _, theta in result.temperatures_along(times)]
        carried = time.perf_counter() - start
        gap = max(float(np.nanmax(np.abs(a - b), initial=0.0)) for a, b in zip(each, along,
                                                                              strict=True))
        print(f"{frames} frames: temperatures_at {from_landing:.3f} s, temperatures_along "
              f"{carried:.3f} s ({from_landing / carried:.1f} x); largest difference "
              f"{gap:.2e} K")
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        export_vtk(result, Path(folder) / "vtk")
        print(f"VTK export, default frames: {time.perf_counter() - start:.3f} s")


if __name__ == "__main__":
    main()
