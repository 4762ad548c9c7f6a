from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import robotprint as rp

SHARED = Path(__file__).resolve().parents[2] / "shared"
COURSE_FILE = SHARED / "data" / "robotprint_data.mat"


@pytest.fixture(scope="session")
def assignment() -> rp.Scenario:
    return rp.load_scenario("assignment")


@pytest.fixture(scope="session")
def small(assignment: rp.Scenario) -> rp.Scenario:
    """The assignment's printer with 60 droplets (0.06 s of extrusion, 0.6 s to settle)."""
    return assignment.with_overrides({"numerics.duration": 0.06, "numerics.settling_time": 0.6})


def gravity_only(scenario: rp.Scenario, **extra: object) -> rp.Scenario:
    over = {"physics.electric": "off", "physics.drag": "off"}
    over.update(extra)
    return scenario.with_overrides(over)


def fit_slope(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])
