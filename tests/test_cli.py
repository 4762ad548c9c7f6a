"""The command line end to end: outputs, summaries, and bad input."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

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


# ---- help, version, flags -------------------------------------------------------------------
def test_version_and_plain_help():
    import robotprint as rp

    version = run("--version")
    assert version.returncode == 0 and version.stdout.strip() == f"robotprint {rp.__version__}"
    for command in ("simulate", "optimize", "target", "tolerance", "reproduce", "show"):
        text = run(command, "--help").stdout
        assert "<bool>" not in text and "╭" not in text, command
    optimize = run("optimize", "--help").stdout
    assert "section.key[i]=value" in " ".join(optimize.split())
    for flag in ("--children", "--mating-range", "--force", "--resume"):
        assert flag in optimize


def test_dask_scheduler_alone_means_the_dask_executor():
    from robotprint.cli import _executor

    assert _executor(None, "tcp://10.0.0.1:8786") == "dask"
    assert _executor("dask", "tcp://10.0.0.1:8786") == "dask"
    assert _executor(None, None) == "threads"
    import robotprint as rp

    with pytest.raises(rp.InputError, match="--dask-scheduler: an address means the dask"):
        _executor("processes", "tcp://10.0.0.1:8786")


# ---- results that stay honest ----------------------------------------------------------------
def test_a_droplet_released_when_the_run_ends_cannot_be_configured():
    """dt 0.7 s (longer than a 0.2 s flight) with no settling time failed after writing
    scenario.toml; now the scenario is refused, and with settling it runs."""
    import robotprint as rp

    with pytest.raises(rp.InputError, match="numerics.settling_time"):
        rp.load_scenario("assignment", ["numerics.dt=0.7", "numerics.settling_time=0"])


@pytest.mark.parametrize("scheme", ["dopri5", "rk4", "seed"])
@pytest.mark.parametrize("dt, settling", [(0.7, None), (1.5, 1.6)])
def test_a_time_step_longer_than_the_flight_works(tmp_path, scheme, dt, settling):
    args = ["simulate", "assignment", "--set", f"numerics.dt={dt}", "--scheme", scheme,
            "--no-figures", "--export", "mat", "--out", str(tmp_path / "o")]
    if settling is not None:
        args += ["--set", f"numerics.settling_time={settling}"]
    proc = run(*args)
    assert proc.returncode == 0, proc.stderr
    with np.load(tmp_path / "o" / "result.npz") as data:
        assert np.isfinite(data["final_temperature"]).all()


def test_mat_export_has_a_status_legend_units_and_the_scenario(tmp_path):
    import tomllib

    import scipy.io

    import robotprint as rp

    out = tmp_path / "o"
    proc = run("simulate", "assignment", *SMALL, "--export", "mat", "--no-figures",
               "--no-compare", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    mat = scipy.io.loadmat(out / "result.mat")
    assert "3 integration failed" in str(mat["status_legend"][0])
    units = mat["units"][0, 0]
    assert str(units["landing_temperature"][0]) == "K" and str(units["flight_time"][0]) == "s"
    scenario = rp.scenario.scenario_from_dict(tomllib.loads(str(mat["scenario"][0])))
    assert scenario == rp.load_scenario(out / "scenario.toml")
    # what result.npz holds, each array with its unit (wall_time was left out)
    with np.load(out / "result.npz") as saved:
        for name in saved.files:
            if name not in ("scheme", "field_on"):
                np.testing.assert_array_equal(np.squeeze(mat[name]), np.squeeze(saved[name]))
                assert str(units[name][0]), name
    # a many-body run's deposits too, as in its result.npz
    from robotprint.io import export_matlab

    stacked = rp.simulate(rp.load_scenario("assignment",
                                           [*SMALL[1::2], "physics.deposition=stack"]))
    export_matlab(stacked, tmp_path / "stack.mat")
    mat = scipy.io.loadmat(tmp_path / "stack.mat")
    for name, values in stacked.saved_arrays().items():
        if name.startswith("deposit_"):
            np.testing.assert_array_equal(np.squeeze(mat[name]), np.squeeze(values))
            assert str(mat["units"][0, 0][name][0]), name


def test_vtk_export_has_the_bed_and_a_frame_count_from_the_run(tmp_path):
    out = tmp_path / "o"
    proc = run("simulate", "assignment", *SMALL, "--export", "vtk", "--no-figures",
               "--no-compare", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    bed = (out / "vtk" / "bed.vtk").read_text()
    assert "POINTS 104 double" in bed and "VERTICES 100 200" in bed
    assert "LINES 1 6\n5 100 101 102 103 100" in bed and "SCALARS charge" in bed
    assert bed.count("-8e-05") == 100
    # 0.03 s of extrusion and 0.5 s of settling: 25 frames per second of the run
    series = json.loads((out / "vtk" / "droplets.vtk.series").read_text())["files"]
    assert len(series) == math.ceil(25 * 0.53) + 1
    proc = run("simulate", "assignment", *SMALL, "--export", "vtk", "--frames", "5",
               "--no-figures", "--no-compare", "--out", str(tmp_path / "five"))
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "five" / "vtk").glob("droplets_*.vtk"))) == 5


# ---- the course's file -------------------------------------------------------------------------
def test_target_course_writes_the_course_file(tmp_path):
    from conftest import COURSE_FILE

    out = tmp_path / "robotprint_data.mat"
    proc = run("target", "course", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "3000 droplets, freefall model" in proc.stdout
    import scipy.io

    ri = scipy.io.loadmat(out)["ri"]
    assert ri.shape == (3, 3000) and np.all(ri[1] == 0)
    from robotprint.io import read_target_meta

    assert read_target_meta(out)["model"] == "freefall"
    # a second run does not replace the file (it may be the course's own) without --force
    out.write_bytes(b"the student's copy")
    again = run("target", "course", "--out", str(out))
    assert again.returncode == 2 and "--force" in again.stderr
    assert out.read_bytes() == b"the student's copy"
    assert run("target", "course", "--out", str(out), "--force").returncode == 0
    link = tmp_path / "link.mat"  # a link to nothing is there too
    link.symlink_to(tmp_path / "nowhere.mat")
    assert run("target", "course", "--out", str(link)).returncode == 2 and link.is_symlink()
    ri = scipy.io.loadmat(out)["ri"]
    if not COURSE_FILE.is_file():
        pytest.skip(f"the course's file is not at {COURSE_FILE}")
    course = scipy.io.loadmat(COURSE_FILE)["ri"]
    assert np.max(np.abs(ri - course)) <= 1e-12


# ---- output folders ---------------------------------------------------------------------------
OPT_FAST = ["--generations", "3", "--tol", "0", "--no-refine"]


@pytest.fixture(scope="module")
def course_npz(tmp_path_factory):
    from robotprint.io import course_target, save_target

    path = tmp_path_factory.mktemp("target") / "target.npz"
    save_target(course_target(), path, meta={"model": "freefall"})
    return path


def test_a_second_run_into_a_folder_is_refused_or_clearly_replaced(tmp_path, course_npz):
    out = tmp_path / "o"
    base = ["optimize", "part2", "--target", str(course_npz), "--out", str(out)]
    first = run(*base, *OPT_FAST)
    assert first.returncode == 0, first.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and "checkpoint.json" in manifest["files"]
    assert set(manifest["files"]) == {p.name for p in out.iterdir()} - {"manifest.json"}
    (out / "notes.txt").write_text("mine\n")  # a file the user put there afterwards
    before = sorted(p.name for p in out.iterdir())
    refused = run(*base, "--optimizer", "cma", *OPT_FAST)
    assert refused.returncode == 2 and "--force" in refused.stderr
    assert sorted(p.name for p in out.iterdir()) == before
    replaced = run(*base, "--optimizer", "cma", "--force", *OPT_FAST)
    assert replaced.returncode == 0, replaced.stderr
    names = {p.name for p in out.iterdir()}
    assert "history.csv" not in names and "checkpoint.json" not in names  # the GA's are gone
    assert (out / "notes.txt").read_text() == "mine\n"  # not the run's: kept, not listed
    manifest = json.loads((out / "manifest.json").read_text())
    assert "--optimizer cma" in manifest["command"] and "notes.txt" not in manifest["files"]
    assert json.loads((out / "best.json").read_text())["optimizer"] == "cma"


def test_a_run_killed_outright_leaves_temporary_files_the_next_run_removes(tmp_path):
    """SIGKILL stops a write between its temporary file and the rename: the file stayed,
    hidden and unlisted, through any later run (the review found one after --force). A
    run holding the folder's lock removes such files, and only those."""
    out = tmp_path / "o"
    first = run("simulate", "assignment", *SMALL, "--no-figures", "--no-compare", "--out",
                str(out))
    assert first.returncode == 0, first.stderr
    (out / "sub").mkdir()
    left = [out / ".print.gif.67a9a2cc.gif", out / ".result.npz.0a1b2c3d.npz",
            out / "sub" / ".frame_0001.vtk.deadbeef.vtk"]
    for path in left:
        path.write_bytes(b"")
    kept = [out / ".notes", out / ".print.gif.not-hex!.gif", out / ".robotprint-mine",
            out / ".notes.20240101", out / "sub" / ".old.cafebabe.csv"]
    for path in kept:
        path.write_text("mine\n")
    again = run("simulate", "assignment", *SMALL, "--no-figures", "--no-compare", "--out",
                str(out), "--force")
    assert again.returncode == 0, again.stderr
    assert not any(path.exists() for path in left)
    assert all(path.read_text() == "mine\n" for path in kept)
    # a folder no run wrote into keeps even such names (its hidden files are the user's)
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    (fresh / ".print.gif.67a9a2cc.gif").write_text("mine\n")
    first = run("simulate", "assignment", *SMALL, "--no-figures", "--no-compare", "--out",
                str(fresh))
    assert first.returncode == 0, first.stderr
    assert (fresh / ".print.gif.67a9a2cc.gif").read_text() == "mine\n"


def test_a_folder_that_is_not_empty_and_has_no_manifest_is_refused(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "thesis.tex").write_text("precious\n")
    for force in ([], ["--force"]):
        proc = run("simulate", "assignment", *SMALL, "--out", str(out), *force)
        assert proc.returncode == 2 and "no manifest.json" in proc.stderr
    assert [p.name for p in out.iterdir()] == ["thesis.tex"]


def test_the_lock_keeps_a_second_run_out_and_a_stale_one_is_taken_over(tmp_path):
    import os

    out = tmp_path / "o"
    out.mkdir()
    lock = out / ".robotprint.lock"
    lock.write_text(json.dumps({"pid": os.getpid(), "host": __import__("socket").gethostname()}))
    proc = run("simulate", "assignment", *SMALL, "--no-figures", "--out", str(out))
    assert proc.returncode == 2 and f"process {os.getpid()}" in proc.stderr
    assert not (out / "result.npz").exists()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock.write_text(json.dumps({"pid": dead.pid, "host": __import__("socket").gethostname()}))
    proc = run("simulate", "assignment", *SMALL, "--no-figures", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert (out / "result.npz").is_file() and not lock.exists()


def test_two_concurrent_runs_into_one_folder(tmp_path):
    out = tmp_path / "o"
    command = [sys.executable, "-m", "robotprint", "simulate", "assignment", *SMALL,
               "--no-figures", "--out", str(out)]
    procs = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    refused = next(err for code, err in results if code == 2)
    assert "another robotprint run" in refused or "earlier run" in refused
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and "result.npz" in manifest["files"]


# ---- optimize: the flags' interplay, warnings, best.json, progress, Ctrl-C ---------------------
def test_parents_do_not_set_children_silently(tmp_path, course_npz):
    base = ["optimize", "part2", "--target", str(course_npz), *OPT_FAST]
    proc = run(*base, "--parents", "4", "--out", str(tmp_path / "a"))
    assert proc.returncode == 2 and "--children" in proc.stderr and "ga.children = 10" in (
        proc.stderr)
    proc = run(*base, "--parents", "4", "--children", "2", "--mating-range", "-0.25", "1.25",
               "--population", "20", "--out", str(tmp_path / "b"))
    assert proc.returncode == 0, proc.stderr
    history = np.genfromtxt(tmp_path / "b" / "history.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(history["evaluations"], [20, 36, 52])  # S, then S - P


def test_free_fall_best_json_has_no_scheme_and_warns_on_a_bound(tmp_path, course_npz):
    design = tmp_path / "narrow.toml"
    design.write_text('scenario = "assignment"\n[parameters]\n'
                      '"arm.rates[0]" = [15.0, 15.5]\n"arm.rates[1]" = [15.0, 16.0]\n'
                      '"arm.rates[2]" = [6.0, 7.0]\n"extrusion.velocity[1]" = [-3.5, -3.0]\n'
                      "[ga]\npopulation = 60\nparents = 10\ngenerations = 20\n")
    proc = run("optimize", str(design), "--target", str(course_npz), "--out",
               str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    best = json.loads((tmp_path / "o" / "best.json").read_text())
    assert best["model"] == "freefall" and "scheme" not in best
    # 5 pi = 15.708 rad/s made the target: the box stops at 15.5
    assert best["design"]["arm.rates[0]"] == pytest.approx(15.5, abs=1e-6)
    warning = [line for line in proc.stderr.splitlines() if "warning" in line]
    assert len(warning) == 1 and "arm.rates[0] = 15.5 on its upper bound" in warning[0]
    assert any("arm.rates[0]" in w for w in best["warnings"])


def test_a_target_made_by_another_model_gives_a_warning(tmp_path):
    from robotprint.io import course_target, save_target

    target = tmp_path / "full.mat"
    save_target(course_target(), target, meta={"model": "full"})
    proc = run("optimize", "part2", "--target", str(target), *OPT_FAST, "--out",
               str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    assert "made by the full model" in proc.stderr
    assert "make the target with the freefall model (robotprint target ... --model freefall)" \
        in proc.stderr
    best = json.loads((tmp_path / "o" / "best.json").read_text())
    assert any("made by the full model" in w for w in best["warnings"])


def test_progress_written_to_a_pipe_is_a_few_plain_lines(tmp_path, course_npz):
    import os

    env = {**os.environ, "ROBOTPRINT_PROGRESS_INTERVAL": "0"}
    proc = subprocess.run([sys.executable, "-m", "robotprint", "optimize", "part2", "--target",
                           str(course_npz), "--out", str(tmp_path / "o"), "--generations", "6",
                           "--tol", "0"], capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "\r" not in proc.stderr and "it/s" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("robotprint: GA")]
    assert 1 <= len(lines) <= 7 and "generation" in lines[0]
    assert any("refinement" in line for line in proc.stderr.splitlines())
    quiet = run("optimize", "part2", "--target", str(course_npz), "--out", str(tmp_path / "q"),
                *OPT_FAST)
    assert quiet.returncode == 0 and quiet.stderr == ""  # a short run prints no progress


def test_progress_on_a_terminal_is_a_bar():
    import io as stdio

    from robotprint.progress import Progress

    class Terminal(stdio.StringIO):
        def isatty(self) -> bool:
            return True

    class File(stdio.StringIO):
        def isatty(self) -> bool:
            return False

    tty, log = Terminal(), File()
    for stream in (tty, log):
        with Progress(100, "frames", unit="frame", stream=stream, interval=3600) as bar:
            for i in range(100):
                bar.update(i + 1)
    assert "\r" in tty.getvalue() and "100/100" in tty.getvalue()
    assert log.getvalue() == ""  # shorter than the interval: nothing in a file


SLOW_DESIGN = """
name = "slow"
scenario = "assignment"
set = ["numerics.duration = 0.4", "numerics.settling_time = 0.5", "numerics.scheme = 'seed'"]
[objective]
model = "full"
[parameters]
"arm.rates[2]" = [8.0, 12.0]
"extrusion.velocity[1]" = [-1.5, -1.0]
"bed.pixel_charge" = [-1e-4, -6e-5]
[ga]
population = 12
parents = 4
generations = 200
tolerance = 0.0
[refine]
enabled = false
"""


def _interruptible() -> None:
    """Run in a child before it starts: SIGINT at its default action. A shell starts a
    background job with SIGINT ignored, a child inherits that, and Python then leaves it
    ignored: a suite run that way would see the runs below ignore the Ctrl-C they are
    sent (finish with 0, or never stop)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _slow_run_past_its_first_checkpoint(tmp_path) -> tuple[subprocess.Popen, Path]:
    """A 200-generation GA started in a child, once its first checkpoint is written:
    the process and its output folder."""
    import time

    design = tmp_path / "slow.toml"
    design.write_text(SLOW_DESIGN)
    target = tmp_path / "t.npz"
    made = run("target", "assignment", "--set", "numerics.duration=0.4", "--set",
               "numerics.settling_time=0.5", "--out", str(target))
    assert made.returncode == 0, made.stderr
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "robotprint", "optimize", str(design),
                             "--target", str(target), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_interruptible)
    deadline = time.time() + 300
    while time.time() < deadline and not (out / "checkpoint.json").exists():
        time.sleep(0.05)
    time.sleep(0.3)
    return proc, out


def test_ctrl_c_exits_130_with_the_resume_command_and_resume_says_where(tmp_path):
    import shlex
    import signal
    import time

    proc, out = _slow_run_past_its_first_checkpoint(tmp_path)
    sent = time.time()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130 and time.time() - sent < 10
    # one line says it was interrupted; before it, on a slow machine, the GA's progress
    lines = err.strip().splitlines()
    assert all(line.startswith("robotprint: GA: ") for line in lines[:-1]), lines
    assert lines[-1].startswith("robotprint: interrupted: optimize stopped")
    generation = json.loads((out / "checkpoint.json").read_text())["generation"]
    assert f"holds generation {generation} of 200" in lines[-1]
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"
    assert not (out / ".robotprint.lock").exists() and not (out / "best.json").exists()
    assert not list(out.glob(".*"))  # no temporary file of a write under way
    command = shlex.split(lines[-1].split("continue with: ")[1])
    assert command[0] == "robotprint" and command[-1] == "--resume"
    resumed = run(*command[1:], "--seed", "1")  # refused: another run
    assert resumed.returncode == 2 and "another run" in resumed.stderr
    resumed = subprocess.Popen([sys.executable, "-m", "robotprint", *command[1:]],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=_interruptible)
    first = resumed.stdout.readline()
    resumed.send_signal(signal.SIGINT)
    resumed.communicate(timeout=300)
    assert first.startswith(f"resuming from {out / 'checkpoint.json'}: generation "
                            f"{generation} of 200 done")


def test_sigterm_ends_a_run_as_ctrl_c_does_with_status_143(tmp_path):
    """kill (a batch system's time limit) sent SIGTERM's default: the process died with
    the folder locked, its manifest "running" and a temporary file of a write under way
    left behind. It now stops as Ctrl-C stops it, and the run resumes."""
    import shlex
    import signal

    proc, out = _slow_run_past_its_first_checkpoint(tmp_path)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 143, err
    lines = err.strip().splitlines()
    assert lines[-1].startswith("robotprint: interrupted: optimize stopped"), lines
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"
    assert not (out / ".robotprint.lock").exists() and not (out / "best.json").exists()
    assert not list(out.glob(".*"))  # no temporary file of a write under way
    command = shlex.split(lines[-1].split("continue with: ")[1])
    resumed = subprocess.Popen([sys.executable, "-m", "robotprint", *command[1:]],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = resumed.stdout.readline()
    resumed.send_signal(signal.SIGTERM)
    resumed.communicate(timeout=300)
    assert first.startswith(f"resuming from {out / 'checkpoint.json'}: generation ")
    assert resumed.returncode in (-signal.SIGTERM, 143)  # (the line comes before the work)


def test_sigterm_while_the_command_starts_ends_it(tmp_path):
    """Before its work starts a command holds nothing, and SIGTERM's default ends it (a
    handler raising KeyboardInterrupt there was swallowed in an import: the run went on
    and ended with status 0)."""
    import signal
    import time

    for delay in (0.3, 0.8, 1.3):
        out = tmp_path / f"o{delay}"
        proc = subprocess.Popen([sys.executable, "-m", "robotprint", "simulate", "example",
                                 "--out", str(out)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
        assert proc.returncode in (-signal.SIGTERM, 143), (delay, proc.returncode, err)
        assert "Traceback" not in err
        if (out / "manifest.json").exists():
            assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"


def test_sigterm_is_handled_only_while_a_commands_work_runs():
    """The handler is installed around the work (:func:`cli._work`) and the default put
    back after it: installed for the whole process, it raised KeyboardInterrupt inside
    start-up imports, which swallowed it."""
    import signal

    from robotprint import cli

    before = signal.getsignal(signal.SIGTERM)
    assert cli._work(lambda: signal.getsignal(signal.SIGTERM)) is cli._terminated
    assert signal.getsignal(signal.SIGTERM) is before


def test_after_freeze_only_the_freezing_threads_writes_land(tmp_path, monkeypatch):
    """The Ctrl-C line names the checkpoint the folder keeps: a worker thread finishing a
    write after the interrupt (as a GA generation may) leaves the file as it was, its
    temporary file goes at once, a write it starts after makes no file, and a second
    freeze removes a temporary file the writer made again by name; the interrupted
    thread's own writes (the manifest) still land. The CLI test above once saw the
    checkpoint move on after its line was written."""
    import threading

    from robotprint import atomic

    monkeypatch.setattr(atomic, "_frozen_by", None)  # undone after the test
    monkeypatch.setattr(atomic, "_in_flight", {})
    path = tmp_path / "checkpoint.json"
    atomic.write_text(path, "generation 5")
    writing, frozen, rewritten, ending = (threading.Event() for _ in range(4))
    errors = []

    def worker() -> None:
        try:
            with atomic.atomic_path(path) as tmp:
                tmp.write_text("generation 6", encoding="utf-8")
                writing.set()
                frozen.wait(10)
                tmp.write_text("generation 6", encoding="utf-8")  # by name: made anew
                rewritten.set()
                ending.wait(10)
        except atomic.FrozenError as exc:
            errors.append(str(exc))
        try:  # a write started now is refused before it makes a file
            with atomic.atomic_path(tmp_path / "later" / "history.csv"):
                errors.append("a write started after the freeze got a temporary file")
        except atomic.FrozenError as exc:
            errors.append(str(exc))

    def temporaries() -> list[str]:
        return sorted(p.name for p in tmp_path.glob(".*"))

    thread = threading.Thread(target=worker)
    thread.start()
    assert writing.wait(10)
    assert len(temporaries()) == 1  # the worker's, half done
    atomic.freeze()
    assert temporaries() == []  # removed at once: none is left if the process ends now
    frozen.set()
    assert rewritten.wait(10)
    assert len(temporaries()) == 1
    atomic.freeze()  # as the CLI does again right before it ends
    assert temporaries() == []
    ending.set()
    thread.join(10)
    assert len(errors) == 2
    assert all("is not written: the process is stopping" in e for e in errors)
    assert path.read_text() == "generation 5"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.json"]
    atomic.write_text(tmp_path / "manifest.json", "interrupted")  # this thread's
    assert (tmp_path / "manifest.json").read_text() == "interrupted"


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_writes_get_the_permissions_the_umask_gives(tmp_path, umask, mode):
    """As open() would give them: set after import too (a program that makes its results
    private), and not by setting the umask to read it."""
    import os
    import stat

    from robotprint import atomic

    before = os.umask(umask)
    try:
        atomic.write_text(tmp_path / "best.json", "{}")
        with atomic.atomic_path(tmp_path / "result.npz") as tmp:
            tmp.write_bytes(b"x")
    finally:
        os.umask(before)
    for name in ("best.json", "result.npz"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode, name


def test_ctrl_c_at_the_terminal_stops_the_worker_processes_too(tmp_path, course_npz):
    """A terminal sends SIGINT to the whole process group: the pool's workers must not
    outlive the run, and nothing may be printed after the one line."""
    import os
    import signal
    import time

    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "robotprint", "optimize", "part2",
                             "--target", str(course_npz), "--out", str(out), "--tol", "0",
                             "--generations", "100000", "--executor", "processes",
                             "--workers", "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_interruptible)
    deadline = time.time() + 300
    while time.time() < deadline and not (out / "checkpoint.json").exists():
        time.sleep(0.05)
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1].startswith("robotprint: interrupted: optimize stopped")
    assert "Traceback" not in err and "Warning" not in err
    for _ in range(50):  # the ended workers are reaped within moments
        left = subprocess.run(["ps", "-o", "pid=", "-g", str(proc.pid)], capture_output=True,
                              text=True).stdout.split()
        if not left:
            break
        time.sleep(0.1)
    assert left == []


def py_optimize(target, out, **kwargs) -> str:
    """``rp.optimize("part2", target, out=out, **kwargs)`` in a fresh interpreter, as a
    user's script runs it (the test session's own registered schemes and laws would
    change the run's identity); its last line: ``cost <Pi>`` or ``InputError: <message>``."""
    args = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
    code = ("import robotprint as rp\n"
            "try:\n"
            f"    print('cost', repr(rp.optimize('part2', {str(target)!r}, out={str(out)!r}, "
            f"{args}).cost))\n"
            "except rp.InputError as exc:\n"
            "    print('InputError:', exc)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip().splitlines()[-1]


SHORT = {"ga": {"generations": 2, "tolerance": 0.0}, "refine_best": False}


def test_a_folder_written_from_python_resumes_on_the_command_line_and_back(tmp_path,
                                                                          course_npz):
    out = tmp_path / "o"
    first = py_optimize(course_npz, out, seed=3, **SHORT)
    assert first.startswith("cost"), first
    earlier = int(np.genfromtxt(out / "history.csv", delimiter=",", names=True)[
        "evaluations"][-1])
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["identity"]
    assert "robotprint.optimize('part2', seed=3" in manifest["command"]
    assert set(manifest["files"]) == {p.name for p in out.iterdir()} - {"manifest.json"}
    assert not (out / ".robotprint.lock").exists()
    proc = run("optimize", "part2", "--target", str(course_npz), "--out", str(out),
               "--seed", "3", "--generations", "4", "--tol", "0", "--no-refine", "--resume")
    assert proc.returncode == 0, proc.stderr
    assert "generation 2 of 4 done" in proc.stdout
    # the count is the whole run's, the time this call's, and the line says which is which
    total, this_run = map(int, re.search(r"; (\d+) evaluations \((\d+) in this run\) in ",
                                         proc.stdout).groups())
    later = np.genfromtxt(out / "history.csv", delimiter=",", names=True)["evaluations"]
    assert total == int(later[-1]) and total - this_run == earlier > 0
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    history = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    assert history["generation"].max() == 4
    # and back: Python continues the command line's run, as it continued Python's
    again = py_optimize(course_npz, out, seed=3, resume=True,
                        ga={"generations": 5, "tolerance": 0.0}, refine_best=False)
    assert again.startswith("cost") and float(again.split()[1]) <= float(first.split()[1])
    assert np.genfromtxt(out / "history.csv", delimiter=",", names=True)[
        "generation"].max() == 5
    # the command line's rules, in Python's words
    refused = py_optimize(course_npz, out, seed=3, **SHORT)
    assert re.match(r"InputError: out: .* holds the files of an earlier run.*give force=True",
                    refused), refused
    refused = py_optimize(course_npz, out, seed=4, resume=True, **SHORT)
    assert re.match(r"InputError: resume: .* holds another run.*resume=True continues",
                    refused), refused
    replaced = py_optimize(course_npz, out, seed=4, force=True, optimizer="cma", **SHORT)
    assert replaced.startswith("cost"), replaced
    assert not (out / "checkpoint.json").exists()  # the GA's files went with force
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious\n")
    refused = py_optimize(course_npz, mine, force=True, **SHORT)
    assert "no manifest.json" in refused, refused
    assert [p.name for p in mine.iterdir()] == ["thesis.tex"]


def test_a_run_where_nothing_lands_says_so(tmp_path):
    proc = run("simulate", "assignment", "--set", "numerics.duration=0.03", "--no-figures",
               "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("none landed, so no mean flight time or spread") == 2


def test_python_keeps_a_held_folder_out_and_checks_a_resume_first(tmp_path, course_npz):
    import os

    import robotprint as rp
    from robotprint.outdir import API, OutputFolder

    short = {"ga": {"generations": 2, "tolerance": 0.0}, "refine_best": False}
    out = tmp_path / "o"
    held = OutputFolder(out, words=API)  # another thread's run of this process
    held.check()
    held.acquire()
    for extra in ({}, {"force": True}, {"resume": True}):
        with pytest.raises(rp.InputError, match=f"another robotprint run .process {os.getpid()}"):
            rp.optimize("part2", course_npz, out=out, **short, **extra)
    held.finish()
    (out / ".robotprint.lock").write_text(json.dumps({"pid": os.getpid()}))  # left over
    rp.optimize("part2", course_npz, out=out, force=True, **short)
    assert not (out / ".robotprint.lock").exists()
    # a resume is checked before the folder is taken: the manifest keeps its record
    before = (out / "manifest.json").read_text()
    # ... and refused in the Python arguments' words, not the command line's flags
    checkpoint = out / "checkpoint.json"
    for broken, words in ((b"{broken", "is not a valid checkpoint .*run without resume=True"),
                          (b"\xff\xfe", "binary data.*run without resume=True"),
                          (b'{"digest": "another"}',
                           "made for another design.*run without resume=True")):
        checkpoint.write_bytes(broken)
        with pytest.raises(rp.InputError, match=words) as refused:
            rp.optimize("part2", course_npz, out=out, resume=True, **short)
        assert "--" not in str(refused.value)
        assert (out / "manifest.json").read_text() == before
    checkpoint.unlink()
    checkpoint.mkdir()
    with pytest.raises(rp.InputError, match="is a folder.*choose another out$"):
        rp.optimize("part2", course_npz, out=out, resume=True, **short)
    checkpoint.rmdir()
    checkpoint.write_text("{broken")
    with pytest.raises(rp.InputError, match="only the GA, the gradient optimizer and the hybrid"):
        rp.optimize("part2", course_npz, out=out, resume=True, optimizer="cma", **short)
    with pytest.raises(rp.InputError, match="^force: give out"):
        rp.optimize("part2", course_npz, force=True, **short)
    # a folder where the run writes a file is refused before the run, not at its end
    taken = tmp_path / "taken"
    (taken / "best.json").mkdir(parents=True)
    manifest = json.dumps({"status": "complete", "files": [], "identity": None})
    (taken / "manifest.json").write_text(manifest)  # an earlier run's, which force replaces
    with pytest.raises(rp.InputError, match="best.json' is a folder.*choose another out$"):
        rp.optimize("part2", course_npz, out=taken, force=True, **short)
    assert sorted(p.name for p in taken.iterdir()) == ["best.json", "manifest.json"]
    assert (taken / "manifest.json").read_text() == manifest
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(rp.InputError, match="does not exist, so resume=True has nothing to "
                                            "continue; run without it to start afresh"):
        rp.optimize("part2", course_npz, out=empty, resume=True, **short)
    assert list(empty.iterdir()) == []


def test_a_folder_an_earlier_version_wrote_without_a_manifest_resumes(tmp_path, course_npz):
    out = tmp_path / "old"
    assert py_optimize(course_npz, out, seed=2, **SHORT).startswith("cost")
    (out / "manifest.json").unlink()  # as rp.optimize wrote it before it kept one
    proc = run("optimize", "part2", "--target", str(course_npz), "--out", str(out),
               "--seed", "2", "--generations", "3", "--tol", "0", "--no-refine", "--resume")
    assert proc.returncode == 0, proc.stderr
    assert "generation 2 of 3 done" in proc.stdout
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    (out / "manifest.json").unlink()
    before = sorted(p.name for p in out.iterdir())
    refused = py_optimize(course_npz, out, seed=5, resume=True, refine_best=False)
    assert refused.startswith("InputError: checkpoint"), refused  # another seed's
    # nothing removes files that no manifest lists, even robotprint's own names
    refused = py_optimize(course_npz, out, seed=5, force=True, optimizer="cma", **SHORT)
    assert "no manifest.json" in refused, refused
    forced = run("optimize", "part2", "--target", str(course_npz), "--out", str(out),
                 "--optimizer", "cma", "--force", *OPT_FAST)
    assert forced.returncode == 2 and "no manifest.json" in forced.stderr
    assert sorted(p.name for p in out.iterdir()) == before
    (out / "notes.txt").write_text("mine\n")  # not a file optimize writes: not adopted
    refused = py_optimize(course_npz, out, seed=2, resume=True, **SHORT)
    assert "no manifest.json" in refused, refused


def test_a_missing_tool_is_not_called_a_write_failure(tmp_path):
    import os

    env = {**os.environ, "IMAGEIO_FFMPEG_EXE": str(tmp_path / "no-ffmpeg")}
    proc = subprocess.run([sys.executable, "-m", "robotprint", "simulate", "example", *SMALL,
                           "--animate", "mp4", "--no-compare", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert lines[-1] == (f"robotprint: error: cannot use '{tmp_path / 'no-ffmpeg'}': No such "
                         "file or directory")


def test_show_prints_a_design_preset_that_loads_as_the_preset(tmp_path):
    from robotprint.design.space import load_design

    proc = run("show", "part2")
    assert proc.returncode == 0, proc.stderr
    copy = tmp_path / "mine.toml"
    copy.write_text(proc.stdout)
    preset, mine = load_design("part2"), load_design(copy)
    assert mine.space.names == preset.space.names
    np.testing.assert_array_equal(mine.space.lower, preset.space.lower)
    np.testing.assert_array_equal(mine.space.upper, preset.space.upper)
    assert mine.spec == preset.spec


def test_a_set_of_a_free_parameter_is_named_where_no_optimizer_uses_its_value(tmp_path,
                                                                               course_npz):
    from robotprint.cli import _unused_overrides
    from robotprint.design.space import load_design

    sets = ["arm.rates[0]=15.5", "extrusion.velocity=[0, -3, 0]", "arm.rates[2]=6.5",
            "numerics.dt=2e-3"]
    design = load_design("part2", sets)
    lines = _unused_overrides(design, sets, "ga", "part2")
    assert len(lines) == 3  # numerics.dt is not a parameter of the design
    assert lines[0].startswith("--set arm.rates[0]: the design searches arm.rates[0] in "
                               "[15, 16]; --optimizer ga searches the box and does not read "
                               "the value given (the gradient optimizer starts from it);")
    assert "extrusion.velocity[1] in [-3.5, -3]" in lines[1] and "its value for it" in lines[1]
    assert all("robotprint show part2" in line for line in lines)
    (hybrid, *_) = _unused_overrides(design, sets, "hybrid", "part2")
    assert "its gradient stage starts from that stage's designs, so neither reads" in hybrid
    # the gradient optimizer's first start is the scenario's value of each scalar, clipped
    # into its box (gradient.first_start)
    from robotprint.design.gradient import first_start

    assert _unused_overrides(design, sets, "gradient", "part2") == []
    far = load_design("part2", ["arm.rates[0]=100"])
    assert first_start(far.space, far.scenario)[0] == 16.0
    (line,) = _unused_overrides(far, ["arm.rates[0]=100"], "gradient", "part2")
    assert line == ("--set arm.rates[0]: arm.rates[0] = 100 lies outside [15, 16], so the "
                    "gradient optimizer's first start clips it into the box")
    (line,) = _unused_overrides(far, ["arm.rates[0]=100"], "ga", "part2")
    assert "starts from it clipped into the box (arm.rates[0] = 100 lies outside" in line
    # a table: the gradient and the hybrid start it from its start, the others search it
    square = load_design("bed-square", ["bed.pixel_charge=1e-6"])
    for optimizer, how in (("gradient", "the table starts from its start, -8e-05"),
                           ("hybrid", "the table starts from its start, -8e-05"),
                           ("ga", "--optimizer ga searches its box"),
                           ("cma", "--optimizer cma searches its box")):
        (line,) = _unused_overrides(square, ["bed.pixel_charge=1e-6"], optimizer, "x.toml")
        assert line == ("--set bed.pixel_charge: bed.pixel_charge is a free parameter of this "
                        f"design and no optimizer reads the value given ({how}); to hold it, "
                        "take it out of the design's [parameters]")
    proc = run("optimize", "part2", "--target", str(course_npz), *OPT_FAST, "--set",
               "arm.rates[0]=15.5", "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    assert [w for w in proc.stderr.splitlines() if "warning" in w] == [
        f"robotprint: warning: {_unused_overrides(design, sets[:1], 'ga', 'part2')[0]}"]
    assert " (no refinement); " in proc.stdout  # --no-refine: no 'before refinement'
    proc = run("optimize", "part2", "--target", str(course_npz), "--generations", "3",
               "--out", str(tmp_path / "r"))
    best = json.loads((tmp_path / "r" / "best.json").read_text())
    assert proc.returncode == 0 and best["refined"], proc.stderr
    assert f" (before refinement {best['cost_before_refinement']:.3e}); " in proc.stdout


def test_the_best_line_gives_a_tables_range_not_its_every_entry(tmp_path):
    from robotprint.cli import _best_values
    from robotprint.design.space import load_design

    space = load_design("bed-square").space
    values = np.linspace(-2e-4, 3e-4, space.size)
    line = _best_values(dict(zip(space.names, values, strict=True)), space, tmp_path)
    assert line == (f"bed.pixel_charge: 100 entries from -0.0002 to 0.0003 (each in "
                    f"{tmp_path / 'best.json'})")
    space = load_design("part2").space
    assert _best_values({n: 1.25 for n in space.names}, space, tmp_path) == ", ".join(
        f"{n} = 1.25" for n in space.names)
