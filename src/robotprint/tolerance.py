"""Fault tolerance: how much does the charged bed forgive an inaccurate robot?

The course module claims that with the charge one prints within the target despite the robot's
inaccuracy. :func:`tolerance_study` measures it by Monte Carlo: each sample perturbs the
arm's initial angles (absolute noise, rad), its rates and the extrusion velocity
(relative noise), prints with and without the charged bed, and compares the landing
points with the unperturbed print of the same setting (the cost Pi and the RMS
landing deviation in m).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

from robotprint.design.cost import pi_denominator, scaled_miss
from robotprint.errors import InputError
from robotprint.forward import integrate_droplets
from robotprint.integrate.status import FAILED, LANDED
from robotprint.physics.kinematics import release_states
from robotprint.scenario import MAX_SAMPLES, check_memory

SETTINGS = ("with", "without")


@dataclass
class ToleranceStudy:
    """Outcome of :func:`tolerance_study`.

    Attributes
    ----------
    pi, deviation, on_bed : dict of "with"/"without" -> (samples,) array
        Pi against the unperturbed print; the deviation, m: the RMS distance of each
        droplet's landing point from where it lands in the unperturbed print (not the
        pattern's spread, which is about the pattern's own mean); the on-bed fraction.
    nominal_on_bed : dict of "with"/"without" -> float
    failed : dict of "with"/"without" -> int
        Droplets of the setting's prints (the unperturbed one and the samples) that could
        not be integrated: they are scored at their last finite states.
    """

    scenario: Any
    samples: int
    angle_noise: float
    rate_noise: float
    extrusion_noise: float
    seed: int
    pi: dict[str, np.ndarray] = field(default_factory=dict)
    deviation: dict[str, np.ndarray] = field(default_factory=dict)
    on_bed: dict[str, np.ndarray] = field(default_factory=dict)
    nominal_on_bed: dict[str, float] = field(default_factory=dict)
    failed: dict[str, int] = field(default_factory=dict)
    wall_time: float = 0.0

    def summary(self) -> dict[str, Any]:
        """Medians and 90th percentiles of Pi and of the deviation (m) from the
        unperturbed print, with and without the bed."""
        out: dict[str, Any] = {
            "scenario": self.scenario.name, "samples": self.samples, "seed": self.seed,
            "angle_noise_rad": self.angle_noise, "rate_noise_relative": self.rate_noise,
            "extrusion_noise_relative": self.extrusion_noise,
        }
        for s in SETTINGS:
            out[s] = {
                "pi_median": float(np.median(self.pi[s])),
                "pi_p90": float(np.percentile(self.pi[s], 90)),
                "deviation_median_m": float(np.median(self.deviation[s])),
                "deviation_p90_m": float(np.percentile(self.deviation[s], 90)),
                "on_bed_mean": float(np.mean(self.on_bed[s])),
                "nominal_on_bed": self.nominal_on_bed[s],
                "failed_droplets": self.failed[s],
            }
        return out


def check_arguments(scenario: Any, samples: int, angle_noise: float, rate_noise: float,
                    extrusion_noise: float) -> None:
    """Refuse study settings that cannot run (before anything runs or is written).

    Raises
    ------
    InputError
        Fewer than 2 or more than :data:`MAX_SAMPLES` samples, a noise that is negative,
        not finite or beyond 1 (rad, or relative), droplets that interact or stack, or a
        study too big for ``numerics.max_memory``.
    """
    if not 2 <= samples <= MAX_SAMPLES:
        raise InputError(f"--samples: must be a whole number in [2, {MAX_SAMPLES}] "
                         f"(got {samples})")
    for name, value in (("--angle-noise", angle_noise), ("--rate-noise", rate_noise),
                        ("--extrusion-noise", extrusion_noise)):
        if not (np.isfinite(value) and 0 <= value <= 1):
            raise InputError(f"{name}: must be a number in [0, 1] (got {value})")
    if scenario.physics.interactions != "off" or scenario.physics.deposition != "point":
        raise InputError("physics.interactions, physics.deposition: the tolerance study "
                         "follows droplets that fly alone; set them to 'off' and 'point'")
    check_memory(scenario, runs=samples + 1)


def tolerance_study(scenario: Any, samples: int = 40, angle_noise: float = 0.01,
                    rate_noise: float = 0.02, extrusion_noise: float = 0.05, seed: int = 0,
                    threads: int | None = None) -> ToleranceStudy:
    """Monte Carlo over robot inaccuracy, with and without the charged bed.

    Parameters
    ----------
    scenario : robotprint.Scenario
    samples : int
        Perturbed prints per setting.
    angle_noise : float
        Standard deviation of the initial link angles' error, rad.
    rate_noise, extrusion_noise : float
        Relative standard deviations of the rates' and the extrusion velocity's errors.
    seed : int
        Seed of the random generator (same seed, same study).
    threads : int, optional
    """
    check_arguments(scenario, samples, angle_noise, rate_noise, extrusion_noise)
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    arm = scenario.arm
    angles = np.asarray(arm.initial_angles) + angle_noise * rng.standard_normal((samples, 3))
    rates = np.asarray(arm.rates) * (1 + rate_noise * rng.standard_normal((samples, 3)))
    extrusion = np.asarray(scenario.extrusion.velocity) * (
        1 + extrusion_noise * rng.standard_normal((samples, 1)))
    times = scenario.release_times()
    n = times.size
    # row 0 is the unperturbed print
    arms = SimpleNamespace(
        base=np.tile(arm.base, (samples + 1, 1)),
        link_lengths=np.tile(arm.link_lengths, (samples + 1, 1)),
        initial_angles=np.vstack([arm.initial_angles, angles]),
        rates=np.vstack([arm.rates, rates]),
    )
    dv = np.vstack([scenario.extrusion.velocity, extrusion])
    initial = release_states(arms, times, dv, scenario.droplet.initial_temperature)
    limit = np.tile(scenario.end_time() - times, samples + 1)
    study = ToleranceStudy(scenario, samples, angle_noise, rate_noise, extrusion_noise, seed)
    half = scenario.bed.size / 2
    for setting in SETTINGS:
        out = integrate_droplets(scenario, initial.reshape(-1, 7), limit,
                                 field=setting == "with", threads=threads)
        landing = out.final[:, :3].reshape(samples + 1, n, 3)
        landed = (out.status == LANDED).reshape(samples + 1, n)
        inside = landed & (np.abs(landing[..., 0]) <= half) & (np.abs(landing[..., 2]) <= half)
        nominal = landing[0]
        denominator = pi_denominator(nominal)
        if not 0.0 < denominator < math.inf:
            raise InputError("scenario: the unperturbed print's droplets all end at the "
                             "origin (or too far out), so Pi against it is undefined")
        study.pi[setting] = scaled_miss(landing[1:], nominal, denominator)
        study.deviation[setting] = np.sqrt(np.mean(np.sum((landing[1:] - nominal) ** 2, -1), -1))
        study.on_bed[setting] = inside[1:].mean(axis=1)
        study.nominal_on_bed[setting] = float(inside[0].mean())
        study.failed[setting] = int(np.count_nonzero(out.status == FAILED))
    study.wall_time = time.perf_counter() - start
    return study

