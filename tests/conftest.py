from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import robotprint as rp

SHARED = Path(__file__).resolve().parents[2] / "shared"
COURSE_FILE = SHARED / "data" / "robotprint_data.mat"  # the course's own, when beside us


@pytest.fixture(scope="session")
def course_file(tmp_path_factory) -> Path:
    """The course's Part 2 file when it is beside the repository, else the package's own
    reproduction of it (``robotprint target course``; equal to the course's within 1e-12
    m, which tests/test_cli.py checks where the course's file is present)."""
    if COURSE_FILE.is_file():
        return COURSE_FILE
    from robotprint.io import course_target, save_target

    path = tmp_path_factory.mktemp("course") / "robotprint_data.mat"
    save_target(course_target(), path, meta={"model": "freefall"})
    return path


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


def outputs_under_each_blas_kernel(script: str) -> dict[str, str]:
    """The standard output of ``python -c script`` under each linear-algebra kernel choice
    this CPU allows: OpenBLAS picks its kernels by the CPU and NumPy its loops, and
    OPENBLAS_CORETYPE and NPY_DISABLE_CPU_FEATURES force a choice (x86-64 Linux only)."""
    flags = Path("/proc/cpuinfo").read_text()
    plain = {k: v for k, v in os.environ.items()
             if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
    variants: dict[str, dict[str, str]] = {"default": {},
                                           "Nehalem": {"OPENBLAS_CORETYPE": "Nehalem"}}
    if " avx2" in flags:
        variants["Haswell"] = {"OPENBLAS_CORETYPE": "Haswell"}
    if " avx" in flags:
        variants["Sandybridge"] = {"OPENBLAS_CORETYPE": "Sandybridge"}
    if " avx512f" in flags:
        variants["SkylakeX"] = {"OPENBLAS_CORETYPE": "SkylakeX"}
        variants["NumPy without AVX-512"] = {"NPY_DISABLE_CPU_FEATURES": "X86_V4"}
    return {name: subprocess.run([sys.executable, "-c", script], env=plain | extra,
                                 capture_output=True, text=True, check=True).stdout
            for name, extra in variants.items()}


#: Where :func:`outputs_under_each_blas_kernel` can force OpenBLAS's kernels.
ON_X86_64_LINUX = sys.platform == "linux" and os.uname().machine == "x86_64"
