"""An animation of the print: the arm, the droplets in flight and on the bed.

MP4 goes through the ffmpeg that ``imageio-ffmpeg`` ships (pip-installable); GIF through
Pillow. With two results (with and without the charged bed) the panels stand side by side.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import imageio.v2 as imageio
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.ticker import MaxNLocator

from robotprint import atomic
from robotprint.physics.kinematics import arm_joints
from robotprint.plots import draw_bed, drawing, new_figure
from robotprint.progress import Progress

if TYPE_CHECKING:  # pragma: no cover
    from robotprint.results import Result


def frame_times(result: Result, frames: int) -> np.ndarray:
    """Evenly spaced frame times from 0 to the end of the run, s."""
    return np.linspace(0.0, result.scenario.end_time(), frames)


def animate(results: list[Result], path: str | Path, frames: int = 90, fps: int = 15,
            titles: list[str] | None = None, progress: bool = True) -> Path:
    """Write an animation of one or more results (which must have trajectories).

    Droplets are coloured by their temperature (colour bar "droplet temperature [K]",
    from the bed's or the air's temperature, whichever is lower, to the release
    temperature); the arm is grey; the pixels are drawn as in
    :func:`robotprint.plots.draw_bed`.

    Parameters
    ----------
    results : list of Result
        Recorded with ``record_interval > 0``; drawn side by side.
    path : path-like
        ``.mp4`` or ``.gif``.
    frames, fps : int
    titles : list of str, optional
    progress : bool
        Show the frames written (a bar on a terminal, a few plain lines otherwise).
    """
    path = Path(path)
    titles = titles or [r.scenario.name for r in results]
    scenario = results[0].scenario
    theta_lo = min(scenario.bed.temperature, scenario.air.temperature)
    theta_hi = scenario.droplet.initial_temperature
    everything = np.concatenate([r.release_position for r in results]
                                + [r.landing_position[r.landed] for r in results])
    everything = everything[np.isfinite(everything).all(axis=1)]
    lo, hi = everything.min(0), everything.max(0)
    half = scenario.bed.size / 2
    lo = np.minimum(lo, [-half, 0, -half])
    hi = np.maximum(hi, [half, 0, half])
    fig = new_figure(figsize=(5.5 * len(results) + 1.2, 5), dpi=80)
    axes = [fig.add_subplot(1, len(results), i + 1, projection="3d") for i in range(len(results))]
    norm = Normalize(vmin=theta_lo, vmax=max(theta_hi, theta_lo + 1e-9))
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap="coolwarm"), ax=axes, shrink=0.7,
                       pad=0.1)
    bar.set_label("droplet temperature [K]", fontsize=8)
    suffix = path.suffix.lower()
    with drawing(path.name), atomic.atomic_path(path) as tmp:
        kwargs = {"fps": fps} if suffix == ".mp4" else {"duration": 1.0 / fps, "loop": 0}
        writer = imageio.get_writer(tmp, format="FFMPEG" if suffix == ".mp4" else "GIF",
                                    **kwargs)
        shown = Progress(frames, f"animating {path.name}", unit="frame", enabled=progress)
        try:
            times = frame_times(results[0], frames)
            cooling = [res.temperatures_along(times) for res in results]
            for k, t in enumerate(times):
                for ax, res, title, temperatures in zip(axes, results, titles, cooling,
                                                        strict=True):
                    ax.cla()
                    present, pos = res.positions_at(float(t))
                    _, theta = next(temperatures)
                    ax.scatter(pos[present, 0], pos[present, 2], pos[present, 1], s=4,
                               c=theta[present], cmap="coolwarm", norm=norm)
                    arm_time = min(float(t), res.scenario.numerics.duration)
                    arm = arm_joints(res.scenario.arm, arm_time)
                    ax.plot(arm[:, 0], arm[:, 2], arm[:, 1], "o-", color="0.3", lw=3)
                    draw_bed(ax, res.scenario, three_d=True, field_on=res.field_on,
                             colorbar=False)
                    ax.set_xlim(lo[0], hi[0])
                    ax.set_ylim(lo[2], hi[2])
                    ax.set_zlim(0, hi[1])
                    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
                        axis.set_major_locator(MaxNLocator(nbins=4))
                    ax.tick_params(labelsize=7)
                    ax.set_xlabel("x [m]")
                    ax.set_ylabel("z [m]")
                    ax.set_zlabel("y [m]")
                    ax.set_title(f"{title}  t = {t:.2f} s", fontsize=9)
                fig.canvas.draw()
                image = np.asarray(fig.canvas.buffer_rgba())[..., :3]
                if suffix == ".mp4":  # the H.264 encoder wants even sizes
                    image = image[: image.shape[0] // 2 * 2, : image.shape[1] // 2 * 2]
                writer.append_data(image)
                shown.update(k + 1)
        finally:
            shown.close()
            writer.close()
    return path
