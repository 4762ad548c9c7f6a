"""The command line end to end: outputs, summaries, and bad input."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

SMALL = ["--set", "numerics.duration=0.03", "--set", "numerics.settling_time=0.5"]


def run(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "robotprint", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_simulate_writes_results_figures_and_exports(tmp_path):
    out = tmp_path / "out"
    proc = run("simulate", "assignment", *SMALL, "--out", str(out), "--export", "vtk",
               "--export", "mat", "--animate", "gif")
    assert proc.returncode == 0, proc.stderr
    assert "30 droplets (30 landed)" in proc.stdout and "wall time" in proc.stdout
    for name in ("result.npz", "scenario.toml", "pattern.png", "toolpath.png",
                 "comparison.png", "result.mat", "print.gif", "vtk/landed.vtk",
                 "vtk/droplets.vtk.series"):
        assert (out / name).is_file(), name
    with np.load(out / "result.npz") as data:
        assert data["landing_position"].shape == (30, 3)
        for key in ("flight_time", "release_time", "landing_temperature"):
            assert data[key].shape == (30,) and np.isfinite(data[key]).all()
    import robotprint as rp

    assert rp.load_scenario(out / "scenario.toml").numerics.duration == 0.03
    import scipy.io

    assert scipy.io.loadmat(out / "result.mat")["ri"].shape == (3, 30)


def test_no_field_and_scheme_flags(tmp_path):
    proc = run("simulate", "assignment", *SMALL, "--scheme", "seed", "--no-field",
               "--no-figures", "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("field off")
    import robotprint as rp

    assert rp.load_scenario(tmp_path / "o" / "scenario.toml").numerics.scheme == "seed"


@pytest.mark.parametrize("args, words", [
    (["--set", "arm.colour=1"], "arm.colour: unknown key"),
    (["--set", "arm.rates[0]=fast"], "arm.rates[0]"),
    (["--set", "droplet.radius=-0.001"], "droplet.radius"),
    (["--set", "material.volume_fraction=2"], "material.volume_fraction"),
    (["--set", "numerics.dt=-1"], "numerics.dt"),
    (["--set", "arm.base[1]=-1"], "below the bed"),
    (["--set", "nonsense"], "--set"),
    (["--scheme", "euler"], "numerics.scheme"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, args, words):
    out = tmp_path / "never"
    proc = run("simulate", "assignment", *args, "--out", str(out))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists()


def test_broken_toml_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[arm]\nrates = [1, 2\n")
    proc = run("simulate", str(bad), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "not valid TOML" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_target_writes_the_course_format(tmp_path):
    out = tmp_path / "t.mat"
    proc = run("target", "assignment", *SMALL, "--model", "freefall", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    import scipy.io

    ri = scipy.io.loadmat(out)["ri"]
    assert ri.shape == (3, 30) and np.all(ri[1] == 0)


@pytest.mark.parametrize("command", [["simulate", "assignment"], ["tolerance", "assignment"],
                                     ["reproduce"]])
def test_out_must_be_a_folder(tmp_path, command):
    taken = tmp_path / "a-file"
    taken.write_text("keep me\n")
    proc = run(*command, "--out", str(taken))
    assert proc.returncode == 2 and "is not a folder" in proc.stderr
    assert taken.read_text() == "keep me\n"
