"""The Result type: what a simulation returns, saved and loaded.

A :class:`Result` holds every droplet's release, landing and outcome (array shapes and
units in :data:`RESULT_ARRAYS`), the scenario that made it, and, when the run recorded
trajectories, the states in flight. ``save`` writes ``result.npz`` and the resolved
``scenario.toml`` into a folder, atomically; :meth:`Result.load` reads them back.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robotprint import atomic
from robotprint.deposits import DEPOSIT_ARRAYS, Deposits
from robotprint.errors import InputError
from robotprint.integrate import bed_temperatures
from robotprint.integrate.status import LANDED, NAMES
from robotprint.physics.model import Model, pack
from robotprint.scenario import Scenario, load_scenario

#: Arrays a result carries, with their shapes and units (also the keys of result.npz).
RESULT_ARRAYS = {
    "release_time": "(N,) s",
    "release_position": "(N, 3) m",
    "release_velocity": "(N, 3) m/s",
    "landing_position": "(N, 3) m; for a droplet that did not land, its last position",
    "landing_velocity": "(N, 3) m/s; likewise",
    "landing_temperature": "(N,) K; likewise",
    "flight_time": "(N,) s; time from release to landing (or to the last state)",
    "landing_time": "(N,) s; release_time + flight_time",
    "final_temperature": "(N,) K at the end of the run (landed droplets cool on the bed)",
    "status": "(N,) int8; 0 landed, 1 not landed in time, 2 left the domain, "
    "3 integration failed, 4 released below the bed",
    "steps": "(N,) int; accepted steps",
    "evaluations": "(N,) int; right-hand-side evaluations",
}


def outcomes_text(outcomes: dict[str, int]) -> str:
    """``Result.summary()["outcomes"]`` in words: "2990 landed, 10 not landed in time"."""
    return ", ".join(f"{count} {name}" for name, count in outcomes.items())


@dataclass
class Result:
    """The outcome of one simulation. Array shapes and units: :data:`RESULT_ARRAYS`.

    ``samples`` (N, S, 7) holds states at flight times ``0, record_interval, ...`` up to
    landing (``sample_count`` (N,) of them), when the run recorded trajectories.
    ``model`` is the packed physics the run used (re-packed from the scenario if absent).
    ``deposits`` is the printed structure of a many-body run
    (:class:`robotprint.deposits.Deposits`; None when droplets are independent).
    """

    scenario: Scenario
    scheme: str
    field_on: bool
    release_time: np.ndarray
    release_position: np.ndarray
    release_velocity: np.ndarray
    landing_position: np.ndarray
    landing_velocity: np.ndarray
    landing_temperature: np.ndarray
    flight_time: np.ndarray
    status: np.ndarray
    steps: np.ndarray
    evaluations: np.ndarray
    wall_time: float
    record_interval: float = 0.0
    samples: np.ndarray | None = None
    sample_count: np.ndarray | None = None
    model: Model | None = field(default=None, repr=False)
    deposits: Deposits | None = field(default=None, repr=False)
    _final_temperature: np.ndarray | None = field(default=None, repr=False)

    # ---- derived -----------------------------------------------------------------------
    @property
    def count(self) -> int:
        """Number of droplets released."""
        return int(self.release_time.size)

    @property
    def landed(self) -> np.ndarray:
        """(N,) bool: droplets that reached the bed."""
        return self.status == LANDED

    @property
    def landing_time(self) -> np.ndarray:
        """(N,) s: release time plus flight time."""
        return self.release_time + self.flight_time

    @property
    def on_bed(self) -> np.ndarray:
        """(N,) bool: landed inside the square bounded by the pixel grid."""
        half = self.scenario.bed.size / 2
        pos = self.landing_position
        return self.landed & (np.abs(pos[:, 0]) <= half) & (np.abs(pos[:, 2]) <= half)

    @property
    def final_temperature(self) -> np.ndarray:
        """(N,) K at the end of the run: landed droplets cool on the bed until then."""
        if self._final_temperature is None:
            self._final_temperature = self.temperatures_at(self.scenario.end_time())[1]
        return self._final_temperature

    def summary(self) -> dict[str, Any]:
        """Counts by outcome, on-bed fraction, mean flight time (s), spread (m), wall time.

        The mean flight time and the spread (the RMS distance of the landed droplets from
        their mean landing point, m) are of the landed droplets: None when none landed.
        """
        landed = self.landed
        pos = self.landing_position[landed]
        counts = {NAMES[code]: int(np.sum(self.status == code)) for code in NAMES}
        return {
            "droplets": self.count,
            "outcomes": {k: v for k, v in counts.items() if v},
            "on_bed_fraction": float(self.on_bed.mean()) if self.count else 0.0,
            "mean_flight_time": float(self.flight_time[landed].mean())
            if landed.any() else None,
            "spread": float(np.sqrt(np.mean(np.sum((pos - pos.mean(0)) ** 2, 1))))
            if landed.any() else None,
            "wall_time": self.wall_time,
        }

    def positions_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Where each droplet is at time ``t`` (s).

        Returns
        -------
        present : (N,) bool
            Released by ``t``.
        positions : (N, 3) m
            Landed droplets at their landing point; droplets in flight from the
            recorded samples (needs a run with ``record_interval > 0``); droplets not
            yet released at their release point.
        """
        present, states = self._states_at(t)
        return present, states[:, :3]

    def temperatures_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Temperature of each droplet at time ``t`` (s): (present (N,), theta (N,) K)."""
        present, states = self._states_at(t)
        theta = states[:, 6].copy()
        on_bed = self.landed & (self.landing_time <= t)
        if self.model is None:
            self.model = pack(self.scenario, field_on=self.field_on)
        theta[on_bed] = bed_temperatures(self.model, self.landing_temperature[on_bed],
                                         t - self.landing_time[on_bed],
                                         self.landing_position[on_bed])
        return present, theta

    def temperatures_along(self, times: Any) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Temperature of each droplet at each of ``times`` (s, non-decreasing), in turn.

        Yields what :meth:`temperatures_at` returns, (present (N,), theta (N,) K), but
        follows the droplets on the bed from one time to the next rather than from their
        landing at every time: a series of F frames costs about what the last frame alone
        does, not F times it. The steps differ, so the temperatures on the bed differ
        from :meth:`temperatures_at`'s by RK4's error at steps of at most 2 ms, about
        1e-9 K.

        Raises
        ------
        InputError
            If ``times`` are not finite or decrease.
        """
        times = np.asarray(times, dtype=float).ravel()
        if not np.isfinite(times).all():
            raise InputError("times: must be finite numbers, s")
        if times.size > 1 and not np.all(np.diff(times) >= 0):
            raise InputError("times: must not decrease (give them sorted)")
        if self.model is None:
            self.model = pack(self.scenario, field_on=self.field_on)
        return self._cooling(times)

    def _cooling(self, times: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        bed = np.zeros(self.count, dtype=bool)  # followed on the bed up to the last time
        theta_bed = np.empty(self.count)
        last = -np.inf
        for t in times:
            present, states = self._states_at(float(t))
            theta = states[:, 6].copy()
            on_bed = self.landed & (self.landing_time <= t)
            fresh = on_bed & ~bed
            start = np.where(fresh, self.landing_temperature, theta_bed)[on_bed]
            since = np.where(fresh, self.landing_time, last)[on_bed]
            theta_bed[on_bed] = bed_temperatures(self.model, start, t - since,
                                                 self.landing_position[on_bed])
            theta[on_bed] = theta_bed[on_bed]
            bed, last = on_bed, float(t)
            yield present, theta

    def _states_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        present = self.release_time <= t
        tau = t - self.release_time
        final = np.column_stack(
            [self.landing_position, self.landing_velocity, self.landing_temperature]
        )
        states = final.copy()
        # a droplet whose last state is after t (to round-off) is in flight at t; at the
        # end of the run every droplet is where the run left it
        flying = present & (tau < self.flight_time * (1 - 1e-12))
        if t >= self.scenario.end_time():
            flying[:] = False
        if flying.any():
            if self.samples is None or self.sample_count is None:
                raise InputError("result: states in flight need a run with record_interval > 0")
            idx = np.flatnonzero(flying)
            s = tau[idx] / self.record_interval
            j = np.minimum(np.floor(s).astype(int), self.sample_count[idx] - 1)
            j = np.maximum(j, 0)
            nxt = np.minimum(j + 1, self.sample_count[idx] - 1)
            w = np.clip(s - j, 0.0, 1.0)[:, None]
            a, b = self.samples[idx, j], self.samples[idx, nxt]
            # past the last sample the droplet is between it and the landing state
            beyond = nxt == j
            b = np.where(beyond[:, None], final[idx], b)
            span = np.where(
                beyond, self.flight_time[idx] - j * self.record_interval, self.record_interval
            )
            w = np.where(
                beyond[:, None],
                np.clip((tau[idx] - j * self.record_interval) / np.maximum(span, 1e-300), 0, 1)[
                    :, None
                ],
                w,
            )
            states[idx] = (1 - w) * a + w * b
            # positions: cubic Hermite on the end states' positions and velocities
            h = np.where(beyond, span, self.record_interval)[:, None]
            h00, h10 = (1 + 2 * w) * (1 - w) ** 2, w * (1 - w) ** 2
            h01, h11 = w * w * (3 - 2 * w), w * w * (w - 1)
            states[idx, :3] = (h00 * a[:, :3] + h10 * h * a[:, 3:6] + h01 * b[:, :3]
                               + h11 * h * b[:, 3:6])
        # not yet released: the droplet is still in the dispenser
        initial = np.column_stack([self.release_position, self.release_velocity,
                                   np.full(self.count, self.scenario.droplet.initial_temperature)])
        states[~present] = initial[~present]
        return present, states

    # ---- output ------------------------------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        """Every array of :data:`RESULT_ARRAYS` by name."""
        return {name: getattr(self, name) for name in RESULT_ARRAYS}

    def saved_arrays(self) -> dict[str, np.ndarray]:
        """What ``result.npz`` holds: :meth:`arrays`, ``scheme``, ``field_on``,
        ``wall_time`` (s) and, for a many-body run, the deposits' arrays
        (``deposit_<name>``, :data:`robotprint.deposits.DEPOSIT_ARRAYS`) and
        ``deposit_step`` (s)."""
        arrays = self.arrays()
        arrays["scheme"] = np.array(self.scheme)
        arrays["field_on"] = np.array(self.field_on)
        arrays["wall_time"] = np.array(self.wall_time)
        if self.deposits is not None:
            arrays.update(self.deposits.arrays())
            arrays["deposit_step"] = np.array(self.deposits.step)
        return arrays

    def save(self, folder: str | Path) -> Path:
        """Write ``result.npz`` (:meth:`saved_arrays`) and the resolved ``scenario.toml``
        into ``folder``, each atomically; return the npz path."""
        arrays = self.saved_arrays()  # everything computed before the first file is written
        toml = self.scenario.to_toml()
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "result.npz"
        with atomic.atomic_path(path, suffix=".npz") as tmp:
            np.savez_compressed(tmp, **arrays)
        atomic.write_text(folder / "scenario.toml", toml)
        return path

    @classmethod
    def load(cls, folder: str | Path) -> Result:
        """Read a result folder written by :meth:`save`.

        Raises
        ------
        InputError
            The folder lacks ``result.npz`` or ``scenario.toml``, or they are unreadable.
        """
        folder = Path(folder)
        scenario = load_scenario(folder / "scenario.toml")
        try:
            with np.load(folder / "result.npz") as data:
                values = {name: data[name] for name in RESULT_ARRAYS
                          if name not in ("landing_time", "final_temperature")}
                scheme, field_on = str(data["scheme"]), bool(data["field_on"])
                wall = float(data["wall_time"]) if "wall_time" in data else 0.0
                final = data["final_temperature"]
                many = ({k: data[f"deposit_{k}"] for k in DEPOSIT_ARRAYS}
                        if "deposit_partner" in data else None)
                step = float(data["deposit_step"]) if many is not None else 0.0
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f"result: cannot read '{folder / 'result.npz'}': {exc}") from None
        result = cls(scenario=scenario, scheme=scheme, field_on=field_on, wall_time=wall,
                     _final_temperature=final, **values)
        if many is not None:
            result.deposits = Deposits(
                position=result.landing_position, landed=result.landed,
                landing_time=result.landing_time, radius=scenario.droplet.radius,
                stacked=scenario.physics.deposition == "stack", step=step, **many)
        return result
