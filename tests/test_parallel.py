"""Executors give the same result, survive a lost worker; pruning leaves the GA unchanged."""

from __future__ import annotations

import json
import multiprocessing
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import robotprint as rp
from robotprint import plots
from robotprint.design.space import load_design
from robotprint.parallel import KILL_ONCE

DESIGN = """
name = "tiny-full"
scenario = "assignment"
set = ["numerics.duration = 0.1", "numerics.settling_time = 0.5", "numerics.scheme = 'seed'"]
[objective]
model = "full"
[parameters]
"arm.rates[2]" = [8.0, 12.0]
"extrusion.velocity[1]" = [-1.6, -0.8]
"bed.pixel_charge" = [-1.2e-4, -4e-5]
[ga]
population = 12
parents = 4
generations = 6
tolerance = 0.0
restart_every = 3
[refine]
enabled = false
"""


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    folder = tmp_path_factory.mktemp("parallel")
    path = folder / "design.toml"
    path.write_text(DESIGN)
    design = load_design(path)
    truth = design.space.apply(design.scenario, np.array([10.3, -1.2, -8e-5]))
    target = rp.simulate(truth).landing_position
    return design, target, folder


def _run(case, name, executor, workers=None, **ga):
    design, target, folder = case
    if ga:
        design = design.with_settings(ga=ga)
    out = folder / name
    result = rp.optimize(design, target, seed=4, out=out, executor=executor, workers=workers)
    best = json.loads((out / "best.json").read_text())
    history = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    return result, best, history


def test_every_executor_gives_the_same_best(case):
    _, reference, ref_history = _run(case, "serial", "serial")
    for name, workers in (("threads", 2), ("processes", 2), ("dask", 2), ("dask", 1)):
        _, best, history = _run(case, f"{name}-{workers}", name, workers)
        assert best == reference, name
        for column in ("best", "mean_parents", "mean_population", "evaluations"):
            np.testing.assert_array_equal(history[column], ref_history[column])


@pytest.mark.parametrize("executor", ["processes", "dask"])
def test_a_lost_worker_is_retried(case, executor, monkeypatch, tmp_path):
    flag = tmp_path / "killed"
    monkeypatch.setenv(KILL_ONCE, str(flag))
    _, best, _ = _run(case, f"lost-{executor}", executor, 2)
    assert flag.is_file()  # a worker really died
    monkeypatch.delenv(KILL_ONCE)
    _, reference, _ = _run(case, f"reference-{executor}", "serial")
    assert best == reference


def test_pruning_leaves_the_ga_unchanged(case):
    plain, best_plain, h_plain = _run(case, "plain", "threads", prune=False)
    pruned, best_pruned, h_pruned = _run(case, "pruned", "threads", prune=True)
    assert best_pruned == best_plain
    np.testing.assert_array_equal(h_pruned["best"], h_plain["best"])
    np.testing.assert_array_equal(h_pruned["mean_parents"], h_plain["mean_parents"])
    assert h_pruned["pruned"].sum() > 0 and h_plain["pruned"].sum() == 0
    # a pruned string counts at its partial cost, a lower bound of the true one
    assert np.all(h_pruned["mean_population"] <= h_plain["mean_population"] + 1e-15)
    label = plots.convergence(pruned.history).axes[0].get_legend_handles_labels()[1][2]
    assert label.startswith("mean of population (a lower bound")
    # top.csv holds exact costs only: each the Pi of its design, recomputed here
    design, target, _ = case
    assert len(pruned.top) >= design.spec.ga.parents
    for values, cost in pruned.top:
        x = np.array([values[n] for n in design.space.names])
        landing = rp.simulate(design.space.apply(design.scenario, x)).landing_position
        assert cost == pytest.approx(rp.cost(landing, target), rel=1e-12, abs=0)


def test_the_pattern_figure_draws_the_best_designs_bed(case, monkeypatch):
    """pattern.png drew the scenario's pixel charge where the charge is a scalar
    parameter of the design, not the best design's."""
    import robotprint.design.optimize as optimize_module

    drawn = []
    original = optimize_module.plots.pattern_over_target

    def capture(landing, target, scenario, **kwargs):
        drawn.append(scenario)
        return original(landing, target, scenario, **kwargs)

    monkeypatch.setattr(optimize_module.plots, "pattern_over_target", capture)
    result, best, _ = _run(case, "drawn", "serial", generations=2)
    (scenario,) = drawn
    assert scenario.bed.pixel_charge == best["design"]["bed.pixel_charge"]
    assert scenario.bed.pixel_charge != case[0].scenario.bed.pixel_charge


def test_single_precision_field_moves_landing_points_by_less_than_1e_8(assignment):
    sc = assignment.with_overrides({"numerics.scheme": "seed", "numerics.duration": 0.5})
    double = rp.simulate(sc).landing_position
    single = rp.simulate(sc.with_overrides({"numerics.field_precision": "single"}))
    error = np.linalg.norm(single.landing_position - double, axis=1)
    assert np.median(error) < 1e-8 and error.max() < 1e-7
    assert error.max() > 0  # it is a different computation


def test_bad_executor_names(case):
    design, target, _ = case
    with pytest.raises(rp.InputError, match=r"^executor: 'gpu' is not one of serial \| threads"):
        rp.optimize(design, target, executor="gpu")


def test_an_unreachable_scheduler_is_an_input_error(case, monkeypatch):
    pytest.importorskip("dask.distributed")
    from robotprint.outdir import CLI
    from robotprint.parallel import DaskExecutor

    design, target, _ = case
    monkeypatch.setattr(DaskExecutor, "connect_timeout", 1.0)
    unreachable = "cannot reach the scheduler at 'tcp://127.0.0.1:1'"
    with pytest.raises(rp.InputError, match=f"^--dask-scheduler: {unreachable}"):
        DaskExecutor(scheduler="tcp://127.0.0.1:1", words=CLI)
    # from Python, the message names the argument, not the command line's flag
    with pytest.raises(rp.InputError, match=f"^scheduler: {unreachable}"):
        rp.optimize(design, target, executor="dask", scheduler="tcp://127.0.0.1:1")


def test_dask_missing_is_named_in_the_callers_words(case, monkeypatch):
    import sys

    from robotprint.outdir import CLI
    from robotprint.parallel import make_executor

    design, target, _ = case
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # the import fails
    extra = ": install the extra, pip install 'robotprint[dask]'"
    with pytest.raises(rp.InputError, match=re.escape(f"executor='dask'{extra}")):
        rp.optimize(design, target, executor="dask")
    with pytest.raises(rp.InputError, match=re.escape(f"--executor dask{extra}")):
        make_executor("dask", words=CLI)


def test_the_jacobian_as_one_batch_gives_the_same_refinement(case):
    from robotprint.design import refine as refine_module
    from robotprint.design.problem import FullModelProblem

    design, target, _ = case
    problem = FullModelProblem(design, target)
    rng = np.random.default_rng(2)
    designs = design.space.lower + design.space.width * rng.random((3, design.space.size))
    batch = problem.residuals_many(designs)
    np.testing.assert_array_equal(batch, np.stack([problem.residuals(x) for x in designs]))
    start = designs[:1]
    batches = []
    many = problem.residuals_many
    problem.residuals_many = lambda x: batches.append(len(x)) or many(x)
    batched = refine_module.refine(problem, start, max_evaluations=4, diff_step=1e-6)[0]
    assert batches and max(batches) == design.space.size  # the columns came as one batch
    problem.residuals_many = lambda x: np.stack([problem.residuals(row) for row in x])
    one_by_one = refine_module.refine(problem, start, max_evaluations=4, diff_step=1e-6)[0]
    np.testing.assert_array_equal(batched.design, one_by_one.design)
    assert batched.cost_after == one_by_one.cost_after < batched.cost_before
    assert batched.evaluations == one_by_one.evaluations


def _integrate_in_child(queue) -> None:
    sc = rp.load_scenario("example", ["numerics.scheme = 'seed'"])
    queue.put(rp.simulate(sc, threads=2).landing_position)


def test_threads_work_in_a_forked_child():
    """The kept thread pools are not inherited by a forked process (its threads would not
    exist there, and a call would wait for them for ever)."""
    sc = rp.load_scenario("example", ["numerics.scheme = 'seed'"])
    here = rp.simulate(sc, threads=2).landing_position  # the parent's pool now exists
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_integrate_in_child, args=(queue,), daemon=True)
    child.start()
    try:
        there = queue.get(timeout=300)
        child.join(timeout=60)
    finally:
        if child.is_alive():
            child.terminate()
    assert child.exitcode == 0
    np.testing.assert_array_equal(there, here)


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (Linux: /proc/*/stat)."""
    from pathlib import Path

    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_process_workers_end_when_the_main_process_is_killed(tmp_path):
    """A worker holds both ends of the pool's task queue, so after a SIGKILL of the main
    process its workers waited for ever (three processes of about 180 MB each were found
    alive 10 minutes on); now each ends with the main process."""
    from robotprint.freefall import freefall_landing
    from robotprint.io import save_target

    design = load_design("part2")
    save_target(freefall_landing(design.scenario), tmp_path / "target.npz")
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "robotprint", "optimize", "part2", "--target",
         str(tmp_path / "target.npz"), "--generations", "100000", "--tol", "0",
         "--no-refine", "--executor", "processes", "--workers", "2", "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not (
            out / "checkpoint.json").exists():
        time.sleep(0.05)
    workers = _children(proc.pid)
    assert proc.poll() is None and len(workers) >= 2, "the run ended before it could be killed"
    proc.kill()
    proc.wait()
    deadline = time.time() + 30
    while time.time() < deadline and any(_running(w) for w in workers):
        time.sleep(0.1)
    alive = [w for w in workers if _running(w)]
    for w in alive:
        os.kill(w, signal.SIGKILL)
    assert not alive, f"{len(alive)} of {len(workers)} worker processes outlived the run"


def _running(pid: int) -> bool:
    """Whether ``pid`` is a live process of Python's multiprocessing (not a zombie, which
    a container whose first process reaps no orphans keeps, nor a reused number)."""
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
        command = open(f"/proc/{pid}/cmdline", "rb").read()
    except OSError:
        return False
    return state != "Z" and b"multiprocessing" in command
