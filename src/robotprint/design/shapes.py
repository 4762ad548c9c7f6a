"""Target patterns of a given shape along a print's own path.

A target pairs every droplet, in release order, with the point where it should land. With
constant rates the arm's fastest link draws circles, so the printed pattern is a chain
of loops (the assignment's "drifting circle"). :func:`shape_pattern` keeps each droplet's
place on its loop and moves it onto another shape of the same area about the same
centre: a pattern the arm alone cannot print, since its loops stay round, while charged
pixels can bend them. :func:`shaped_target` does it for a scenario's own print.
"""

from __future__ import annotations

import math

import numpy as np

from robotprint.errors import InputError

#: The shapes :func:`shaped_target` draws.
SHAPES = ("square", "circle")


def _window_mean(values: np.ndarray, width: int) -> np.ndarray:
    """The mean of ``values`` (N, k) over one period of ``width`` rows centred on each row
    (an even period takes its two end rows at half weight, so that the window is centred
    and still spans exactly one period); near the ends, the first or last full window's."""
    count = values.shape[0]
    width = max(1, min(width, count - 1 if width % 2 == 0 else count))
    if width % 2:
        kernel = np.ones(width)
    else:
        kernel = np.ones(width + 1)
        kernel[[0, -1]] = 0.5
    kernel /= width
    half = kernel.size // 2
    out = np.empty_like(values, dtype=float)
    for column in range(values.shape[1]):
        valid = np.convolve(values[:, column], kernel, mode="valid")
        out[half:half + valid.size, column] = valid
        out[:half, column] = valid[0]
        out[half + valid.size:, column] = valid[-1]
    return out


def shape_pattern(landing: np.ndarray, period: float, spacing: float,
                  shape: str = "square") -> np.ndarray:
    """Move every droplet of a looping pattern onto a shape of the same area.

    Each droplet's loop is the ``period`` of the arm's fastest link about it: its centre c
    is the mean landing point of those droplets and its radius R their mean distance from
    c. The droplet at angle phi about c goes to ``c + a R u(phi)``: on a square of
    half-side ``a R`` with ``a = sqrt(pi) / 2`` (the square of the circle's area;
    ``u = (cos phi, sin phi) / max(|cos phi|, |sin phi|)``), or back on the circle of
    radius R (``circle``: the loops made round and regular).

    Parameters
    ----------
    landing : (N, 3) m, in release order (y = 0)
    period : s, the loop period (2 pi / |rate| of the fastest link)
    spacing : s between releases
    shape : {"square", "circle"}

    Returns
    -------
    (N, 3) m, on y = 0
    """
    if shape not in SHAPES:
        raise InputError(f"shape: '{shape}' is not {' | '.join(SHAPES)}")
    landing = np.asarray(landing, dtype=float)
    if landing.ndim != 2 or landing.shape[1] != 3 or landing.shape[0] < 3:
        raise InputError("target: a shaped target needs the landing points of at least 3 "
                         "droplets")
    if not (np.isfinite(period) and period > 0 and spacing > 0):
        raise InputError("arm.rates: a shaped target needs a turning arm (a loop period)")
    width = int(round(period / spacing))
    flat = landing[:, [0, 2]]
    centre = _window_mean(flat, width)
    offset = flat - centre
    radius = _window_mean(np.linalg.norm(offset, axis=1)[:, None], width)[:, 0]
    # math.atan2, not NumPy's: its AVX-512 loop differs in the last bits between CPUs
    phi = np.array([math.atan2(z, x) for x, z in offset])
    direction = np.column_stack([np.cos(phi), np.sin(phi)])
    if shape == "square":
        direction = 0.5 * math.sqrt(math.pi) * direction / np.max(np.abs(direction), axis=1,
                                                                  keepdims=True)
    points = centre + radius[:, None] * direction
    out = np.zeros_like(landing)
    out[:, 0], out[:, 2] = points[:, 0], points[:, 1]
    return out


def loop_period(scenario) -> float:
    """The period (s) of the arm's fastest link: the loops of the printed pattern."""
    rate = float(np.max(np.abs(scenario.arm.rates)))
    return 2.0 * math.pi / rate if rate > 0 else math.inf


def shaped_target(scenario, shape: str = "square",
                  landing: np.ndarray | None = None) -> np.ndarray:
    """A scenario's print with every loop made a ``shape`` (:func:`shape_pattern`).

    Parameters
    ----------
    scenario : robotprint.Scenario
    shape : {"square", "circle"}
    landing : (N, 3) m, optional
        The print to reshape (default: :func:`robotprint.simulate` of the scenario, which
        must land every droplet).

    Returns
    -------
    (N, 3) m, a target in release order
    """
    if landing is None:
        from robotprint.forward import simulate

        result = simulate(scenario)
        if not result.landed.all():
            raise InputError(f"scenario: {int((~result.landed).sum())} droplets did not land; "
                             "a target needs every droplet on the bed")
        landing = result.landing_position
    times = scenario.release_times()
    spacing = float(times[1] - times[0]) if times.size > 1 else scenario.numerics.dt
    return shape_pattern(landing, loop_period(scenario), spacing, shape)
