"""Inverse design: objectives, the GA, refinement, checkpoints, targets."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

import robotprint as rp
from conftest import ON_X86_64_LINUX, gravity_only, outputs_under_each_blas_kernel
from robotprint.design.cost import cost
from robotprint.design.ga import run_ga
from robotprint.design.problem import FreefallProblem, FullModelProblem
from robotprint.design.space import load_design
from robotprint.freefall import freefall_landing

GENERATOR = {"arm.rates[0]": 5 * math.pi, "arm.rates[1]": 5 * math.pi,
             "arm.rates[2]": 2 * math.pi, "extrusion.velocity[1]": -math.pi}


@pytest.fixture(scope="module")
def course_target(course_file) -> np.ndarray:
    return rp.load_target(course_file, 3000)


def test_freefall_agrees_with_time_stepping_without_field_and_drag(small):
    sc = gravity_only(small, **{"arm.rates": [3.0, -2.0, 8.0],
                                "extrusion.velocity": [0.2, -1.0, 0.1]})
    exact = freefall_landing(sc)
    for scheme in ("dopri5", "rk4"):
        np.testing.assert_allclose(rp.simulate(sc, scheme=scheme).landing_position, exact,
                                   rtol=0, atol=1e-11)


def test_compiled_costs_equal_the_numpy_closed_form(course_target):
    design = load_design("part2")
    problem = FreefallProblem(design, course_target)
    rng = np.random.default_rng(0)
    designs = design.space.lower + design.space.width * rng.random((16, 4))
    got = problem.evaluate(designs)
    rates = designs[:, :3]
    extrusion = np.zeros((16, 3))
    extrusion[:, 1] = designs[:, 3]
    ref = cost(freefall_landing(design.scenario, rates[:, None, :][:, 0], extrusion),
               course_target)
    np.testing.assert_allclose(got, ref, rtol=1e-11)
    assert problem.evaluations == 16


def test_compiled_costs_with_gravity_that_is_not_vertical():
    """The compiled Pi with g = (0.7, -9.81, -0.4) m/s^2 against the closed form written
    here from the release states: t solves y0 + vy t + gy t^2 / 2 = 0 (the later root),
    x = x0 + vx t + gx t^2 / 2 and likewise z; the tests above all have g along -y."""
    from dataclasses import replace

    from robotprint.physics.kinematics import dispenser_state

    design = load_design("part2")
    g = np.array([0.7, -9.81, -0.4])
    tilted = replace(design, scenario=design.scenario.with_overrides({"fields.gravity": g}))
    target = freefall_landing(design.scenario)  # any points on the bed
    rng = np.random.default_rng(1)
    designs = design.space.lower + design.space.width * rng.random((6, 4))
    got = FreefallProblem(tilted, target).evaluate(designs)
    times = tilted.scenario.release_times()
    for x, pi in zip(designs, got, strict=True):
        case = tilted.space.apply(tilted.scenario, x)
        p0, v0 = dispenser_state(case.arm, times)
        v0 = v0 + np.asarray(case.extrusion.velocity)
        t = (v0[:, 1] + np.sqrt(v0[:, 1] ** 2 - 2 * g[1] * p0[:, 1])) / -g[1]
        landing = p0 + v0 * t[:, None] + 0.5 * g * t[:, None] ** 2
        landing[:, 1] = 0.0
        miss = np.linalg.norm(landing - target, axis=1).sum()
        assert pi == pytest.approx(miss / np.linalg.norm(target, axis=1).sum(),
                                   rel=1e-11)


def test_cost_is_the_courses_measure_and_refuses_what_it_cannot_score():
    """Pi by hand: targets 1 m and 2 m from the origin, the first missed by 1 m, gives
    1 / 3; a population of two designs gives one Pi each. Inputs Pi cannot be computed
    from are refused in one line naming the argument (they gave NumPy's broadcast
    error, or a NaN)."""
    target = [[1.0, 0.0, 0.0], [0.0, 0.0, 2.0]]
    printed = [[1.0, 0.0, 1.0], [0.0, 0.0, 2.0]]
    assert rp.cost(printed, target) == 1.0 / 3.0
    np.testing.assert_array_equal(rp.cost([printed, target], target), [1.0 / 3.0, 0.0])
    for generated, tgt, words in (
            ([printed[0]], target, "generated: the landing points must be (..., 2, 3) to "
                                   "match the target's 2 points, got shape (1, 3)"),
            (np.zeros((2, 2, 2)), target, "got shape (2, 2, 2)"),
            (np.array(printed) * 1j, target, "generated: the points hold complex numbers"),
            (printed, np.zeros((2, 3)), "target: every point is at the origin"),
            (printed, [[1.0, 0.0, np.nan]] * 2, "target: the points hold non-finite"),
            (printed, np.ones((2, 3), dtype=bool), "target: the points hold bool values"),
            ((np.array(printed) == 1.0).astype(object), target, "generated: the points "
                                                                "hold object values"),
            ([[None, 0.0, 0.0], [0.0, 0.0, 2.0]], target, "hold object values"),
            (np.array([[1, "1", 0], [0, 0, 2]], dtype=object), target, "hold object values"),
            (np.ma.masked_invalid([[np.nan, 0.0, 0.0], [0.0, 0.0, 2.0]]), target,
             "generated: the points hold masked entries"),
            ([[1.0, 0.0], [0.0, 0.0, 2.0]], target, "generated: the points must be (..., N, "
                                                    "3) numbers"),
            (printed, target[:1], "to match the target's 1 point, got shape (2, 3)")):
        with pytest.raises(rp.InputError, match=re.escape(words)):
            rp.cost(generated, tgt)
    # a landing point that is not finite makes that design's Pi not finite, not an error
    assert math.isinf(rp.cost([[np.inf, 0.0, 0.0], [0.0, 0.0, 2.0]], target))


def test_free_fall_refuses_releases_that_have_no_landing():
    """A droplet released below the bed whose upward speed cannot carry it to y = 0
    (v_y^2 + 2 g y0 < 0, g > 0 the magnitude) has no landing point: the free fall names
    how many, counted here from the release states, and says nothing through NumPy."""
    sc = rp.load_scenario("example", {"arm.base": [0.0, 0.5, 0.0]})
    _, states = rp.initial_states(sc)
    g = -sc.fields.gravity[1]
    unreachable = states[:, 4] ** 2 + 2.0 * g * states[:, 1] < 0.0
    assert 0 < unreachable.sum() < unreachable.size
    with pytest.raises(rp.InputError, match=re.escape(
            f"free fall: {unreachable.sum()} of {unreachable.size} droplets have no landing "
            f"point (droplet {np.flatnonzero(unreachable)[0]} the first): released below "
            "the bed (y < 0)")):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            rp.freefall_landing(sc)


def test_the_course_file_was_made_by_5pi_5pi_2pi_minus_pi(course_target):
    design = load_design("part2")
    problem = FreefallProblem(design, course_target)
    x = np.array([GENERATOR[n] for n in design.space.names])
    assert problem.evaluate(x[None])[0] < 1e-13
    assert cost(problem.landing(x), course_target) < 1e-13


def test_a_resumed_runs_rate_counts_its_own_designs(tmp_path):
    """A GA resumed for one more generation evaluates population - parents designs; its
    designs/s is those over its own time (it counted every generation's)."""
    design = load_design("part2").with_settings(
        ga={"population": 20, "parents": 4, "children": 4, "generations": 2, "tolerance": 0.0},
        refine={"enabled": False})
    target = freefall_landing(design.scenario)
    first = rp.optimize(design, target, seed=0, out=tmp_path)
    assert first.designs_per_second * first.wall_time == pytest.approx(first.evaluations)
    longer = design.with_settings(ga={"generations": 3})
    again = rp.optimize(longer, target, seed=0, out=tmp_path, resume=True)
    assert again.evaluations == first.evaluations + 16
    assert again.designs_per_second * again.wall_time == pytest.approx(16)


def test_part2_on_the_course_file_reaches_pi_below_1e_6(course_file, tmp_path):
    result = rp.optimize("part2", course_file, seed=7, out=tmp_path)
    assert result.cost < 1e-6
    assert result.cost_before_refinement < 0.2
    for name, value in GENERATOR.items():
        assert result.design[name] == pytest.approx(value, abs=1e-6)
    best = json.loads((tmp_path / "best.json").read_text())
    assert best["cost"] == result.cost and best["design"] == result.design
    history = np.genfromtxt(tmp_path / "history.csv", delimiter=",", names=True)
    assert np.all(np.diff(history["best"]) <= 0)  # parents are kept: monotone
    top = (tmp_path / "top.csv").read_text().splitlines()
    assert top[0].startswith("rank,arm.rates[0]") and len(top) >= 5
    for name in ("convergence.png", "pattern.png", "checkpoint.json"):
        assert (tmp_path / name).is_file()


def test_ga_keeps_parents_without_reevaluating_them(course_target):
    design = load_design("part2").with_settings(ga={"tolerance": 0.0, "generations": 12})
    problem = FreefallProblem(design, course_target)
    result = run_ga(problem, design.spec.ga, seed=1)
    s, p = 100, 10
    assert result.evaluations == problem.evaluations == s + 11 * (s - p)
    assert np.all(np.diff(result.history["best"]) <= 0)
    assert np.all((result.population >= design.space.lower)
                  & (result.population <= design.space.upper))


def test_same_seed_same_result_other_seed_other_path(course_target):
    design = load_design("part2").with_settings(ga={"generations": 8, "tolerance": 0.0})
    a = run_ga(FreefallProblem(design, course_target), design.spec.ga, seed=5)
    b = run_ga(FreefallProblem(design, course_target), design.spec.ga, seed=5)
    c = run_ga(FreefallProblem(design, course_target), design.spec.ga, seed=6)
    np.testing.assert_array_equal(a.population, b.population)
    np.testing.assert_array_equal(a.costs, b.costs)
    assert not np.array_equal(a.population, c.population)


def test_restarts_shrink_the_box_around_the_best(course_target):
    design = load_design("part2").with_settings(
        ga={"generations": 7, "tolerance": 0.0, "restart_every": 3, "restart_shrink": 0.25})
    problem = FreefallProblem(design, course_target)
    seen = []
    run_ga(problem, design.spec.ga, seed=2, on_generation=lambda s: seen.append(
        (s.generation, s.upper - s.lower, s.population[0].copy(), s.lower.copy(),
         s.upper.copy())))
    states = {g: rest for g, *rest in seen}
    for restart in (3, 6):
        width, best, lower, upper = states[restart]
        previous = states[restart - 1][0]
        # the new box is centred on the best, shrunk, and clipped to the bounds
        assert np.all(width <= 0.25 * previous + 1e-12)
        assert np.all(lower <= best) and np.all(best <= upper)
        np.testing.assert_allclose(lower, np.maximum(design.space.lower, best - 0.125 * previous))
    assert np.all(states[1][0] == design.space.width) and np.all(states[2][0] == states[1][0])


def test_cma_and_de_run_on_the_same_problem(course_target):
    from robotprint.design.baselines import run_cma, run_de

    design = load_design("part2")
    for runner in (run_cma, run_de):
        problem = FreefallProblem(design, course_target)
        found = runner(problem, seed=0, tolerance=0.02, max_evaluations=20000)
        assert found.cost < 0.02 and 0.02 in found.reached
        assert found.evaluations == problem.evaluations


_BLAS_SCRIPT = """
import numpy as np
from robotprint.design.problem import FreefallProblem
from robotprint.design.refine import refine
from robotprint.design.space import load_design
part2 = load_design("part2")
truth = part2.space.lower + part2.space.width * np.linspace(0.3, 0.7, part2.space.size)
target = FreefallProblem(part2, np.ones((3000, 3))).landing(truth)
target = target + 1e-3 * np.random.default_rng(0).standard_normal(target.shape)
problem = FreefallProblem(part2, target)
starts = part2.space.lower + part2.space.width * np.array(
    [np.full(part2.space.size, 0.5), np.linspace(0.35, 0.6, part2.space.size)])
for record in refine(problem, starts, max_evaluations=30):
    print([float(v).hex() for v in record.design], float(record.cost_after).hex())
"""


@pytest.mark.skipif(not ON_X86_64_LINUX, reason="OpenBLAS's names of x86-64 kernels")
def test_the_refinement_is_the_same_bits_whatever_blas_kernels_the_cpu_gets():
    """The refinement (a target it cannot reach, so that it takes many steps) must give
    the same bits with each kernel choice: with SciPy's least_squares it did not
    (Nehalem's kernels moved this result in its 13th digit)."""
    outputs = outputs_under_each_blas_kernel(_BLAS_SCRIPT)
    assert outputs["default"].count("\n") == 2
    assert len(set(outputs.values())) == 1, outputs


def test_the_bounded_least_squares_solver_against_independent_solutions():
    """The refinement's solver on problems with known minimisers: a linear least-squares
    problem (NumPy's lstsq inside the box; SciPy's lsq_linear with a bound active) and
    Rosenbrock's residuals, to 1e-9."""
    from scipy.optimize import lsq_linear

    from robotprint.design.refine import bounded_least_squares, forward_differences

    rng = np.random.default_rng(4)
    a = rng.standard_normal((40, 3))
    start = np.full(3, 0.5)
    b = a @ np.array([0.2, 0.5, 0.7]) + 0.01 * rng.standard_normal(40)
    free = np.linalg.lstsq(a, b, rcond=None)[0]
    assert np.all((free > 0.0) & (free < 1.0))
    u, _, _ = bounded_least_squares(lambda u: a @ u - b, lambda u, r: a, start, 50)
    np.testing.assert_allclose(u, free, atol=1e-9)
    b = a @ np.array([0.2, 1.3, 0.4])  # its unbounded minimiser is outside the box
    reference = lsq_linear(a, b, bounds=(0.0, 1.0), tol=1e-14).x
    assert abs(reference[1] - 1.0) < 1e-12
    u, _, _ = bounded_least_squares(lambda u: a @ u - b, lambda u, r: a, start, 50)
    np.testing.assert_allclose(u, reference, atol=1e-9)

    def rosenbrock(v):
        x, y = 4.0 * v - 2.0  # the box [-2, 2]^2
        return np.array([10.0 * (y - x * x), 1.0 - x])

    jacobian = forward_differences(lambda vs: np.stack([rosenbrock(v) for v in vs]))
    u, best, _ = bounded_least_squares(rosenbrock, jacobian, np.array([0.2, 0.9]), 200)
    np.testing.assert_allclose(4.0 * u - 2.0, [1.0, 1.0], atol=1e-6)
    assert best < 1e-12

    def edge(v):  # not finite beyond 0.7: a trial step there is rejected, not taken
        return np.array([v[0] - 0.9]) if v[0] <= 0.7 else np.array([np.nan])

    u, best, _ = bounded_least_squares(edge, lambda v, r: np.ones((1, 1)), np.array([0.5]),
                                       60)
    assert 0.6 < u[0] <= 0.7 and np.isfinite(best)
    # why it stopped, one line each
    line = lambda u: np.array([u[0] - 0.25])  # noqa: E731
    ones = lambda u, r: np.ones((1, 1))  # noqa: E731
    assert bounded_least_squares(line, ones, np.array([0.5]), 1)[2] == "the evaluations are spent"
    assert bounded_least_squares(line, ones, np.array([0.25]), 9)[2] == "the sum of squares is 0"
    assert bounded_least_squares(lambda u: np.array([np.nan]), ones, np.array([0.5]), 9)[2] == \
        "the residuals are not finite at the start"
    assert bounded_least_squares(line, lambda u, r: np.full((1, 1), np.nan),
                                 np.array([0.5]), 9)[2] == "the Jacobian is not finite"
    held = bounded_least_squares(lambda u: np.array([u[0] + 1.0]), ones, np.array([0.5]), 9)
    assert held[0][0] == 0.0 and held[2].startswith("the gradient is 0 in every coordinate")


def test_full_model_objective_matches_simulate(small):
    design = load_design("section2.2", ["numerics.duration=0.01"])
    sc = design.scenario
    x = np.array([11.0, 1.5, 9.0, -1.2, -0.8e-7])
    target = np.ones((sc.release_times().size, 3))
    problem = FullModelProblem(design, target)
    assert problem.fast
    reference = rp.simulate(design.space.apply(sc, x)).landing_position
    np.testing.assert_array_equal(problem.landing(x), reference)
    assert problem.evaluate(np.array([x]))[0] == pytest.approx(cost(reference, target))


def test_designs_that_change_the_softening_are_not_batched(tmp_path):
    """Each design keeps its own softening length: the batched costs equal each design
    simulated on its own (a batch packs one softening for all its designs)."""
    from robotprint.physics.model import pack_groups

    path = tmp_path / "soft.toml"
    path.write_text("""
scenario = "assignment"
set = ["numerics.duration = 0.02", "numerics.settling_time = 0.5", "numerics.scheme = 'seed'",
       "bed.pixel_charge = -1e-3"]
[objective]
model = "full"
[parameters]
"bed.softening_length" = [1e-6, 0.05]
""")
    design = load_design(path)
    target = np.ones((design.scenario.release_times().size, 3))
    problem = FullModelProblem(design, target)
    x = np.array([[1e-6], [0.05]])
    alone = [cost(rp.simulate(design.space.apply(design.scenario, row),
                              scheme="seed").landing_position, target) for row in x]
    np.testing.assert_array_equal(problem.evaluate(x), alone)
    assert alone[0] != alone[1]
    with pytest.raises(rp.InputError, match="bed.softening_length"):
        pack_groups([design.space.apply(design.scenario, row) for row in x])


def test_target_files_round_trip_and_bad_targets(tmp_path, small):
    points = freefall_landing(small)
    for suffix in (".mat", ".npz", ".csv"):
        path = tmp_path / f"t{suffix}"
        from robotprint.io import save_target

        save_target(points, path)
        np.testing.assert_array_equal(rp.load_target(path, points.shape[0]), points)
    # a CSV written by hand: comments, a header and blank lines (docs/design.md's table)
    (tmp_path / "hand.csv").write_text("# my target, m\nx,y,z\n\n0.1,0,0.2\n# more\n"
                                       "0.3,0,-0.4\n")
    np.testing.assert_array_equal(rp.load_target(tmp_path / "hand.csv"),
                                  [[0.1, 0.0, 0.2], [0.3, 0.0, -0.4]])
    with pytest.raises(rp.InputError, match="has 60 droplets, the design releases 3000"):
        rp.load_target(tmp_path / "t.mat", 3000)
    import scipy.io

    scipy.io.savemat(tmp_path / "no_ri.mat", {"x": np.zeros((3, 5))})
    with pytest.raises(rp.InputError, match="no variable 'ri'"):
        rp.load_target(tmp_path / "no_ri.mat")
    scipy.io.savemat(tmp_path / "bad_shape.mat", {"ri": np.zeros((4, 5))})
    with pytest.raises(rp.InputError, match="must be 3 x N"):
        rp.load_target(tmp_path / "bad_shape.mat")
    (tmp_path / "junk.mat").write_bytes(b"not a mat file")
    with pytest.raises(rp.InputError, match="cannot read"):
        rp.load_target(tmp_path / "junk.mat")
    with pytest.raises(rp.InputError, match="no such file"):
        rp.load_target(tmp_path / "missing.mat")


@pytest.mark.parametrize("text, words", [
    ('[parameters]\n"arm.rates[0]" = [16.0, 15.0]\n', "low < high"),
    ('[parameters]\n"arm.rates[0]" = [15.0, 15.0]\n', "low < high"),
    ('[parameters]\n"arm.speed[0]" = [1.0, 2.0]\n', "parameters.arm.speed[0]"),
    ('[parameters]\n"droplet.radius" = [1e-3, 2e-3]\n', "freefall objective"),
    ('[parameters]\n"arm.rates[5]" = [1.0, 2.0]\n', "out of range"),
    ('[parameters]\n', "at least one free parameter"),
    ('[parameters]\n"arm.rates[0]" = [1.0, 2.0]\n[ga]\npopulation = 5\nparents = 4\n',
     "ga.population"),
    ('[parameters]\n"arm.rates[0]" = [1.0, 2.0]\n[refine]\ndiff_step = 0.7\n',
     "refine.diff_step"),
])
def test_bad_design_files(tmp_path, course_file, text, words):
    path = tmp_path / "d.toml"
    path.write_text(text)
    with pytest.raises(rp.InputError) as err:
        load_design(path)
    assert words in str(err.value)
    proc = subprocess.run([sys.executable, "-m", "robotprint", "optimize", str(path), "--target",
                           str(course_file), "--out", str(tmp_path / "o")], capture_output=True,
                          text=True)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr and not (tmp_path / "o").exists()


def test_optimize_cli_with_a_wrong_target(tmp_path, small):
    from robotprint.io import save_target

    save_target(freefall_landing(small), tmp_path / "short.mat")
    proc = subprocess.run([sys.executable, "-m", "robotprint", "optimize", "part2", "--target",
                           str(tmp_path / "short.mat"), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "60 droplets, the design releases 3000" in proc.stderr
    assert not (tmp_path / "o").exists()


def _design_file(tmp_path):
    path = tmp_path / "slow.toml"
    path.write_text("""
name = "slow"
scenario = "assignment"
set = ["numerics.duration = 0.4", "numerics.scheme = 'seed'"]
[objective]
model = "full"
[parameters]
"arm.rates[2]" = [8.0, 12.0]
"extrusion.velocity[1]" = [-1.5, -1.0]
"bed.pixel_charge" = [-1e-4, -6e-5]
[ga]
population = 12
parents = 4
generations = 14
tolerance = 0.0
restart_every = 5
[refine]
enabled = false
""")
    return path


def test_a_killed_run_resumes_to_the_same_best(tmp_path):
    design = _design_file(tmp_path)
    target = tmp_path / "target.npz"
    sc = load_design(design).scenario.with_overrides({"arm.rates[2]": 10.3,
                                                      "extrusion.velocity[1]": -1.2})
    from robotprint.io import save_target

    save_target(rp.simulate(sc).landing_position, target)
    command = [sys.executable, "-m", "robotprint", "optimize", str(design), "--target",
               str(target), "--seed", "11"]
    whole = subprocess.run([*command, "--out", str(tmp_path / "whole")], capture_output=True,
                           text=True, timeout=600)
    assert whole.returncode == 0, whole.stderr
    out = tmp_path / "killed"
    proc = subprocess.Popen([*command, "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    checkpoint = out / "checkpoint.json"
    deadline = time.time() + 300
    generation = 0
    while time.time() < deadline and proc.poll() is None:
        if checkpoint.is_file():
            generation = json.loads(checkpoint.read_text())["generation"]
            if generation >= 4:
                break
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = json.loads(checkpoint.read_text())["generation"]
    assert 4 <= killed_at < 14 and not (out / "best.json").exists()
    resumed = subprocess.run([*command, "--out", str(out), "--resume"], capture_output=True,
                             text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((out / "best.json").read_text()) == json.loads(
        (tmp_path / "whole" / "best.json").read_text())
    a = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "whole" / "history.csv", delimiter=",", names=True)
    for column in ("generation", "best", "mean_parents", "mean_population", "evaluations"):
        np.testing.assert_array_equal(a[column], b[column])


def test_a_finished_run_resumed_ends_with_the_same_files(tmp_path):
    """Resuming after the last generation refines the same strings: the checkpoint keeps
    which costs are exact (it did not, and such a resume, after 40 generations whose
    parents had nearly merged, ranked 2 distinct designs in top.csv instead of 10 and
    wrote another best.json)."""
    from robotprint.io import save_target

    design = load_design("part2")
    case = design.space.apply(design.scenario, np.array([14.0, 16.0, 7.0, -3.0]))
    save_target(freefall_landing(case), tmp_path / "target.npz")
    command = [sys.executable, "-m", "robotprint", "optimize", "part2", "--target",
               str(tmp_path / "target.npz"), "--generations", "40", "--tol", "0", "--seed",
               "3", "--out", str(tmp_path / "run")]
    first = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    files = {name: (tmp_path / "run" / name).read_text() for name in ("best.json", "top.csv")}
    assert len(files["top.csv"].splitlines()) > 3
    again = subprocess.run([*command, "--resume"], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    for name, text in files.items():
        assert (tmp_path / "run" / name).read_text() == text, name


def test_a_finished_run_resumed_with_more_generations_goes_on_as_one_run(tmp_path):
    """The stopping rule is not part of a run's identity: 6 generations, then resumed
    to 10, end exactly as one run of 10."""
    design = _design_file(tmp_path)
    target = tmp_path / "target.npz"
    from robotprint.io import save_target

    sc = load_design(design).scenario.with_overrides({"arm.rates[2]": 10.3})
    save_target(rp.simulate(sc).landing_position, target)
    command = [sys.executable, "-m", "robotprint", "optimize", str(design), "--target",
               str(target), "--seed", "3"]

    def optimize(out, *extra):
        proc = subprocess.run([*command, "--out", str(tmp_path / out), *extra],
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout

    optimize("whole", "--generations", "10")
    optimize("parts", "--generations", "6")
    said = optimize("parts", "--generations", "6", "--resume")
    assert "the GA had ended (give more --generations to go on)" in said.splitlines()[0]
    said = optimize("parts", "--generations", "10", "--resume")
    assert "continuing with generation 7" in said.splitlines()[0]
    assert json.loads((tmp_path / "parts" / "best.json").read_text()) == json.loads(
        (tmp_path / "whole" / "best.json").read_text())
    # one that had ended on its tolerance asks for a lower one, not more generations
    said = optimize("parts", "--generations", "20", "--tol", "1", "--resume")
    assert "the GA had ended (give a lower --tol to go on)" in said.splitlines()[0]
    said = optimize("parts", "--generations", "10", "--tol", "1", "--resume")
    assert "the GA had ended (give a lower --tol and more --generations to go on)" in \
        said.splitlines()[0]


def test_a_design_on_a_bound_that_prints_the_target_exactly_is_not_doubted():
    """The on-bound warning says the optimum may lie outside the box; at Pi = 0 nothing
    outside can do better, so it is not given (it is at any Pi above 0)."""
    from robotprint.design.optimize import design_warnings

    design = load_design("part2")
    space = design.space
    best = space.as_dict(space.lower.copy())  # every parameter on its lower bound
    assert design_warnings(design, best, cost=0.0) == []
    doubted = design_warnings(design, best, cost=1e-12)
    assert len(doubted) == 1 and "on its lower bound" in doubted[0]
    assert design_warnings(design, best) == doubted  # no cost given: as before


def test_a_target_of_another_size_than_the_printers_is_named_in_a_warning():
    """The course's target written in mm (1000 times too far out) or moved 10 m aside
    cannot be printed by any design of the box; the warning gives the two sizes, the
    target's and the best print's (median distance from the y axis), computed here from
    the target and the best design's free fall. The target itself: no such warning."""
    from robotprint.design.optimize import scale_warning
    from robotprint.io import course_target

    design = load_design("part2").with_settings(ga={"generations": 3, "tolerance": 0.0},
                                                refine={"enabled": False})
    target = course_target()
    result = rp.optimize(design, target, seed=0)
    assert not any("as far from the y axis" in w for w in result.warnings)
    for moved in (1000 * target, target + [10.0, 0.0, 0.0]):
        result = rp.optimize(design, moved, seed=0)
        (line,) = [w for w in result.warnings if "as far from the y axis" in w]
        landing = freefall_landing(design.space.apply(design.scenario, np.array(
            [result.design[n] for n in design.space.names])))
        far = np.median(np.hypot(moved[:, 0], moved[:, 2]))
        near = np.median(np.hypot(landing[:, 0], landing[:, 2]))
        assert far / near > 10 and result.cost > 0.5
        assert line.startswith(f"the target lies {far / near:.3g} times as far from the y "
                               f"axis as the best design's print (median {far:.3g} m against "
                               f"{near:.3g} m), so Pi = {result.cost:.3g} cannot")
    # a Pi below 0.5: no such warning, whatever the sizes
    assert scale_warning(landing, moved, 0.4) == ""
    assert scale_warning(landing, moved, 0.6) == line.replace(
        f"Pi = {result.cost:.3g}", "Pi = 0.6")


def test_a_best_design_whose_heat_cannot_be_followed_is_named_in_a_warning(tmp_path,
                                                                          monkeypatch):
    """The search leaves temperatures out; a best design whose droplets, charged by 0.047
    C pixels, fly at tens of km/s and heat by drag beyond following lands in the search
    but fails in simulate, and is named; the worked example's own design is not."""
    from robotprint.design.optimize import heat_warning
    from robotprint.integrate.status import FAILED, LANDED

    path = tmp_path / "hot.toml"
    path.write_text("""
name = "hot"
scenario = "example"
set = ["numerics.release_interval = 200"]
[objective]
model = "full"
[parameters]
"arm.rates[0]" = [5.0, 30.0]
"arm.rates[1]" = [0.5, 3.0]
"arm.rates[2]" = [5.0, 30.0]
"extrusion.velocity[1]" = [-3.5, -0.5]
"bed.pixel_charge" = [-1e-1, 1e-1]
""")
    design = load_design(path)
    target = rp.simulate(design.scenario).landing_position
    problem = FullModelProblem(design, target)
    hot = np.array([16.38377675, 0.7969408738, 15.13974698, -2.005465224, -0.04704006735])
    searched = problem.outcome(hot).status
    heated = rp.simulate(design.space.apply(design.scenario, hot)).status
    assert (searched == LANDED).all() and (heated == FAILED).all()
    assert heat_warning(problem, hot, searched).startswith(
        "50 of the best design's 50 droplets cannot be integrated with the heat model on")
    own = np.array([design.scenario.arm.rates[0], design.scenario.arm.rates[1],
                    design.scenario.arm.rates[2], design.scenario.extrusion.velocity[1],
                    design.scenario.bed.pixel_charge])
    assert heat_warning(problem, own, problem.outcome(own).status) == ""

    def short_of_memory(*args, **kwargs):
        raise MemoryError("no room for the heated run")

    monkeypatch.setattr("robotprint.forward.simulate", short_of_memory)  # the result stays
    assert heat_warning(problem, own, problem.outcome(own).status) == (
        "the best design could not be run with its heat model on, to check it: no room for "
        "the heated run")


def test_a_target_written_with_z_up_is_named_in_a_warning():
    """Landing points lie on the bed, y = 0 with y up. The course's target with y and z
    swapped (the droplets' heights set to their z) cannot be matched, and says so; the
    target itself, and one with 1 mm of noise in y, do not."""
    from robotprint.design.optimize import design_warnings
    from robotprint.io import course_target

    design = load_design("part2")
    best = design.space.as_dict(design.space.lower + 0.5 * design.space.width)
    target = course_target()
    assert design_warnings(design, best, target=target) == []
    noisy = target + [0.0, 1e-3, 0.0] * np.random.default_rng(0).standard_normal(target.shape)
    assert design_warnings(design, best, target=noisy) == []
    swapped = target[:, [0, 2, 1]]
    warned = design_warnings(design, best, target=swapped)
    assert len(warned) == 1 and warned[0].startswith("the target's points lie off the bed's "
                                                     "plane y = 0 (median |y| = ")
    assert "swap its y and z" in warned[0]
