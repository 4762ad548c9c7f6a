"""Run the forward model: where every droplet lands, when, and how hot.

:func:`simulate` releases one droplet per ``numerics.release_interval`` steps from the
moving dispenser, integrates each with the chosen scheme until it lands (or its time
runs out, or it leaves the domain, or it cannot be integrated), and returns a
:class:`Result`. Every droplet is accounted for in ``Result.status``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from robotprint.errors import InputError
from robotprint.integrate.status import LANDED, NAMES
from robotprint.kinematics import dispenser_state
from robotprint.scenario import Scenario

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


@dataclass
class Result:
    """The outcome of one simulation. Array shapes and units: :data:`RESULT_ARRAYS`.

    ``samples`` (N, S, 7) holds states at flight times ``0, record_interval, ...`` up to
    landing (``sample_count`` (N,) of them), when the run recorded trajectories.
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
        """Counts by outcome, on-bed fraction, mean flight time (s), spread (m), wall time."""
        landed = self.landed
        pos = self.landing_position[landed]
        counts = {NAMES[code]: int(np.sum(self.status == code)) for code in NAMES}
        return {
            "droplets": self.count,
            "outcomes": {k: v for k, v in counts.items() if v},
            "on_bed_fraction": float(self.on_bed.mean()) if self.count else 0.0,
            "mean_flight_time": float(self.flight_time[landed].mean()) if landed.any() else 0.0,
            "spread": float(np.sqrt(np.mean(np.sum((pos - pos.mean(0)) ** 2, 1))))
            if landed.any()
            else 0.0,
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
        from robotprint.physics.thermal import bed_contact, bed_temperature

        present, states = self._states_at(t)
        theta = states[:, 6].copy()
        on_bed = self.landed & (self.landing_time <= t)
        elapsed = t - self.landing_time[on_bed]
        theta[on_bed] = bed_temperature(
            bed_contact(self.scenario), self.landing_temperature[on_bed], elapsed
        )
        return present, theta

    def _states_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        present = self.release_time <= t
        tau = t - self.release_time
        final = np.column_stack(
            [self.landing_position, self.landing_velocity, self.landing_temperature]
        )
        states = final.copy()
        # a droplet whose last state is at or after t (to round-off) is in flight at t
        flying = present & (tau < self.flight_time * (1 - 1e-12))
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
        return {
            "release_time": self.release_time,
            "release_position": self.release_position,
            "release_velocity": self.release_velocity,
            "landing_position": self.landing_position,
            "landing_velocity": self.landing_velocity,
            "landing_temperature": self.landing_temperature,
            "flight_time": self.flight_time,
            "landing_time": self.landing_time,
            "final_temperature": self.final_temperature,
            "status": self.status,
            "steps": self.steps,
            "evaluations": self.evaluations,
        }

    def save(self, folder: str | Path) -> Path:
        """Write ``result.npz`` and the resolved ``scenario.toml`` atomically into ``folder``."""
        from robotprint import io

        return io.save_result(self, folder)


def initial_states(
    scenario: Scenario, rates: np.ndarray | None = None, extrusion: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Release times (N,) s and initial states (N, 7) of every droplet.

    ``rates`` (3,) rad/s and ``extrusion`` (3,) m/s replace the scenario's if given.
    """
    times = scenario.release_times()
    arm = scenario.arm
    if rates is not None:
        arm = SimpleNamespace(base=arm.base, link_lengths=arm.link_lengths,
                              initial_angles=arm.initial_angles, rates=rates)
    dv = scenario.extrusion.velocity if extrusion is None else extrusion
    return times, release_states(arm, times, dv, scenario.droplet.initial_temperature)


def release_states(arm: Any, times: np.ndarray, extrusion: np.ndarray,
                   temperature: float) -> np.ndarray:
    """Droplet states at release (..., N, 7): at the dispenser, with its velocity plus
    the extrusion velocity, at the given temperature.

    ``arm``'s fields and ``extrusion`` may be (3,) or (..., 3) for many arms at once
    (see :func:`robotprint.kinematics.dispenser_state`).
    """
    position, velocity = dispenser_state(arm, times)
    dv = np.asarray(extrusion, dtype=float)[..., None, :]
    states = np.empty(position.shape[:-1] + (7,))
    states[..., :3] = position
    states[..., 3:6] = velocity + dv
    states[..., 6] = temperature
    return states


def simulate(
    scenario: Scenario | str,
    scheme: str | None = None,
    field: bool = True,
    record_interval: float = 0.0,
    threads: int | None = None,
) -> Result:
    """Simulate a printer.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario, or a preset name or TOML path for :func:`robotprint.load_scenario`.
    scheme : {"dopri5", "rk4", "seed"}, optional
        Overrides ``numerics.scheme``.
    field : bool
        False switches the pixel field off (``--no-field``).
    record_interval : float
        If > 0, record every droplet's state at this flight-time interval (s), for
        pictures, animations and exports.
    threads : int, optional
        Numba threads to use (default: all cores). Results do not depend on it.

    Returns
    -------
    Result
    """
    from robotprint.scenario import load_scenario

    if isinstance(scenario, str | Path):
        scenario = load_scenario(scenario)
    if scheme is not None:
        scenario = scenario.with_overrides({"numerics.scheme": scheme})
    num = scenario.numerics
    times, initial = initial_states(scenario)
    time_limit = scenario.end_time() - times
    start = time.perf_counter()
    out = integrate(scenario, initial, time_limit, field, record_interval, threads)
    wall = time.perf_counter() - start
    final = out["final"]
    return Result(
        scenario=scenario,
        scheme=num.scheme,
        field_on=field,
        release_time=times,
        release_position=initial[:, :3].copy(),
        release_velocity=initial[:, 3:6].copy(),
        landing_position=final[:, :3].copy(),
        landing_velocity=final[:, 3:6].copy(),
        landing_temperature=final[:, 6].copy(),
        flight_time=out["flight_time"],
        status=out["status"],
        steps=out["steps"],
        evaluations=out["evaluations"],
        wall_time=wall,
        record_interval=record_interval,
        samples=out.get("samples"),
        sample_count=out.get("sample_count"),
    )


def integrate(
    scenario: Scenario,
    initial: np.ndarray,
    time_limit: np.ndarray,
    field: bool = True,
    record_interval: float = 0.0,
    threads: int | None = None,
) -> dict[str, np.ndarray]:
    """Integrate droplets from given initial states (N, 7) for given flight times (N,) s.

    Uses the compiled kernels when every chosen submodel has one, else the NumPy path.
    Returns a dict of ``final`` (N, 7), ``flight_time``, ``status``, ``steps``,
    ``evaluations`` and, if recording, ``samples`` and ``sample_count``.
    """
    from robotprint.physics.registry import is_compiled

    if not is_compiled(scenario.physics):
        return _integrate_reference(scenario, initial, time_limit, field, record_interval)
    from robotprint.physics.model import pack

    params, pixels = pack(scenario, field_on=field)
    return run_kernel(scenario, initial, time_limit, params, pixels, record_interval, threads)


def run_kernel(
    scenario: Scenario,
    initial: np.ndarray,
    time_limit: np.ndarray,
    params: np.ndarray,
    pixels: np.ndarray,
    record_interval: float = 0.0,
    threads: int | None = None,
    field_factor: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Run the compiled kernel of ``numerics.scheme`` on packed model arrays.

    ``params`` and ``pixels`` come from :func:`robotprint.physics.model.pack`;
    ``field_factor`` (N,) gives each droplet its own field factor (default
    ``params[Q_OVER_M]``), so droplets of designs with different pixel charges can share
    one call. Returns the dict of :func:`integrate`.
    """
    import numba

    from robotprint.integrate import SCHEMES
    from robotprint.physics.layout import Q_OVER_M

    num = scenario.numerics
    n = initial.shape[0]
    capacity = 0
    if record_interval > 0:
        capacity = int(np.ceil(float(np.max(time_limit, initial=0.0)) / record_interval)) + 2
    out = {
        "samples": np.zeros((n, capacity, 7)),
        "sample_count": np.zeros(n, dtype=np.int64),
        "final": np.empty((n, 7)),
        "flight_time": np.empty(n),
        "status": np.empty(n, dtype=np.int8),
        "steps": np.empty(n, dtype=np.int64),
        "evaluations": np.empty(n, dtype=np.int64),
    }
    kernel = SCHEMES[num.scheme].kernel
    if field_factor is None:
        field_factor = np.full(n, params[Q_OVER_M])
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    # hand out loop iterations (blocks, droplets) one at a time: their costs differ
    chunk = numba.set_parallel_chunksize(1)
    try:
        kernel(
            np.ascontiguousarray(initial, dtype=float),
            np.ascontiguousarray(time_limit, float),
            np.ascontiguousarray(field_factor, dtype=float),
            num.dt,
            num.tolerance,
            num.max_steps,
            params,
            pixels,
            float(record_interval),
            out["samples"],
            out["sample_count"],
            out["final"],
            out["flight_time"],
            out["status"],
            out["steps"],
            out["evaluations"],
        )
    finally:
        numba.set_num_threads(previous)
        numba.set_parallel_chunksize(chunk)
    if record_interval <= 0:
        del out["samples"], out["sample_count"]
    return out


def _integrate_reference(
    scenario: Scenario,
    initial: np.ndarray,
    time_limit: np.ndarray,
    field: bool,
    record_interval: float,
) -> dict[str, np.ndarray]:
    from robotprint.integrate import reference

    num = scenario.numerics
    if num.scheme == "dopri5":
        raise InputError(
            "numerics.scheme: a registered (uncompiled) submodel runs with 'rk4' or 'seed' only"
        )
    if record_interval > 0:
        raise InputError("record_interval: not available with a registered submodel")
    model = reference.ReferenceModel(scenario, field_on=field)
    out = reference.run(
        model, num.scheme, initial, time_limit, num.dt, num.max_steps, num.domain_radius
    )
    out["evaluations"] = out["steps"] * (1 if num.scheme == "seed" else 4)
    return out
