"""The cost Pi of a printed pattern against its target (the course module's measure)."""

from __future__ import annotations

from typing import Any

import numpy as np

from robotprint.errors import InputError
from robotprint.io import checked_target, real_points


def cost(generated: Any, target: Any) -> np.ndarray | float:
    """Pi = sum_i |r_des_i - r_gen_i| / sum_i |r_des_i|, over droplets in release order.

    Parameters
    ----------
    generated : array_like (..., N, 3), m
        Landing points of one design or of a population. A point that is not finite
        makes its design's Pi not finite.
    target : array_like (N, 3), m
        Finite real points, not all at the origin.

    Returns
    -------
    float or (...,) array, dimensionless

    Raises
    ------
    InputError
        A target :func:`robotprint.io.checked_target` refuses, or landing points that
        are not real numbers or not of shape (..., N, 3).
    """
    target = checked_target(target)
    generated = real_points(generated, "generated", layout="(..., N, 3)")
    if generated.ndim < 2 or generated.shape[-2:] != target.shape:
        count = target.shape[0]
        raise InputError(f"generated: the landing points must be (..., {count}, 3) to match "
                         f"the target's {count} point{'s' if count > 1 else ''}, got shape "
                         f"{generated.shape}")
    return scaled_miss(generated, target, pi_denominator(target))


def pi_denominator(target: np.ndarray) -> float:
    """Pi's denominator sum_i |r_des_i| (m) of target points (N, 3), m."""
    return float(np.linalg.norm(target, axis=-1).sum())


def scaled_miss(generated: np.ndarray, target: np.ndarray,
                denominator: float) -> np.ndarray | float:
    """Pi of landing points (..., N, 3) against target points (N, 3), m, both already
    checked, given the target's :func:`pi_denominator`; see :func:`cost`."""
    value = np.linalg.norm(target - generated, axis=-1).sum(-1) / denominator
    return float(value) if np.ndim(value) == 0 else value
