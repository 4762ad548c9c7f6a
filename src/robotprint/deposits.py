"""The printed structure: where the deposited droplets rest, how high, how charged, how hot.

A :class:`Deposits` comes with a :class:`robotprint.results.Result` of a many-body run
(``physics.interactions`` or ``physics.deposition = "stack"``): every droplet's resting
centre in 3D, what it rests on, its height, its charge and temperature at the end of the
run, and the touching pairs. Array shapes and units: :data:`DEPOSIT_ARRAYS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: A touching pair whose centres are closer than 2R (1 - OVERLAP) rests inside each other.
OVERLAP = 1e-3

#: Arrays a Deposits carries (saved in result.npz with the prefix ``deposit_``).
DEPOSIT_ARRAYS = {
    "partner": "(N,) int; what each deposit rests on: -1 the bed, i >= 0 droplet i, "
    "-3 at rest in contact (capture = rest), -2 not deposited",
    "on_bed": "(N,) bool; the deposit touches the bed, rather than resting on deposits only "
    "(Result.on_bed is another thing: landed inside the pixel square)",
    "charge": "(N,) C; each droplet's charge at the end of the run",
    "temperature": "(N,) K; at the end of the run (stack: from the deposits' heat network)",
    "pairs": "(P, 2) int; touching deposits (stack)",
    "peak_interaction": "(N,) m/s^2; the largest Coulomb acceleration a droplet got from the "
    "other droplets and the deposits in flight",
}


@dataclass
class Deposits:
    """The deposited droplets of one many-body run.

    Attributes
    ----------
    position : (N, 3) m
        Resting centres (for a droplet that did not land, its last position).
    landed : (N,) bool
    landing_time : (N,) s
    radius : float, m
    stacked : bool
        ``physics.deposition = "stack"`` (centres rest at y >= R) rather than ``point``
        (centres on y = 0).
    partner, on_bed, charge, temperature, pairs, peak_interaction : see :data:`DEPOSIT_ARRAYS`
    step : float
        The global step of the run, s.
    sums : dict
        Stage sums of the pair field by method (``direct``, ``fmm``).
    """

    position: np.ndarray
    landed: np.ndarray
    landing_time: np.ndarray
    radius: float
    stacked: bool
    partner: np.ndarray
    on_bed: np.ndarray
    charge: np.ndarray
    temperature: np.ndarray
    pairs: np.ndarray
    peak_interaction: np.ndarray
    step: float = 0.0
    sums: dict[str, int] | None = None

    @property
    def height(self) -> np.ndarray:
        """(N,) m: the top of each deposit above the bed (y + R stacked, 0 as points)."""
        if not self.stacked:
            return np.zeros(len(self.position))
        return self.position[:, 1] + self.radius

    @property
    def layer(self) -> np.ndarray:
        """(N,) int: 0 on the bed, one more than what a deposit rests on (-1 not landed)."""
        layer = np.full(len(self.position), -1, dtype=np.int64)
        order = np.argsort(self.landing_time, kind="stable")
        for i in order:
            if not self.landed[i]:
                continue
            p = self.partner[i]
            if p >= 0 and layer[p] >= 0:
                layer[i] = layer[p] + 1
            elif p == -3:  # at rest in contact: by height, in diameters of a close packing
                layer[i] = max(0, int(round((self.position[i, 1] - self.radius)
                                            / (np.sqrt(2.0 / 3.0) * 2.0 * self.radius))))
            else:
                layer[i] = 0
        return layer

    def height_profile(self, times: Any) -> np.ndarray:
        """The structure's highest point (m) at each of ``times`` (s): its deposits so far."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        height = self.height
        out = np.zeros(times.size)
        landed = np.flatnonzero(self.landed)
        if landed.size == 0:
            return out
        order = landed[np.argsort(self.landing_time[landed], kind="stable")]
        running = np.maximum.accumulate(height[order])
        count = np.searchsorted(self.landing_time[order], times, side="right")
        out[count > 0] = running[count[count > 0] - 1]
        return out

    @property
    def pair_distances(self) -> np.ndarray:
        """(P,) m: the centre distance of each touching pair, 2R where two deposits
        touch, less where they rest inside each other."""
        pairs = np.asarray(self.pairs, dtype=np.int64).reshape(-1, 2)
        return np.linalg.norm(self.position[pairs[:, 0]] - self.position[pairs[:, 1]], axis=1)

    def summary(self) -> dict[str, Any]:
        """Deposits, layers, highest point (m), touching pairs and those that rest inside
        each other (centres closer than 2R by more than 0.1 %), mean and extreme charge
        (C) and temperature (K)."""
        landed = self.landed
        if not landed.any():
            return {"deposits": 0}
        distances = self.pair_distances
        return {
            "deposits": int(landed.sum()),
            "layers": int(self.layer.max()) + 1,
            "max_height": float(self.height[landed].max()),
            "touching_pairs": int(len(self.pairs)),
            "overlapping_pairs": int(np.sum(distances < 2.0 * self.radius * (1.0 - OVERLAP))),
            "closest_centres": float(distances.min()) if distances.size else None,
            "on_bed": int(self.on_bed[landed].sum()),
            "mean_charge": float(self.charge[landed].mean()),
            "mean_temperature": float(self.temperature[landed].mean()),
            "max_temperature": float(self.temperature[landed].max()),
        }

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of :data:`DEPOSIT_ARRAYS`, keyed ``deposit_<name>``."""
        return {f"deposit_{k}": np.asarray(getattr(self, k)) for k in DEPOSIT_ARRAYS}
