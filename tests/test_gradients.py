"""Exact derivatives through the accurate scheme, array parameters, gradient optimizers.

The derivatives are compared with central finite differences of the forward model (a
computation that shares nothing with them but the forward driver); the recovery test
matches a target made from a known random charge table.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

import robotprint as rp
from conftest import ON_X86_64_LINUX, outputs_under_each_blas_kernel
from robotprint.design import gradient as gradient_module
from robotprint.design.cost import cost
from robotprint.design.problem import FullModelProblem
from robotprint.design.sensitivity import Derivatives, cost_gradient
from robotprint.design.shapes import shape_pattern
from robotprint.design.space import load_design
from robotprint.io import read_target_meta
from robotprint.physics.coulomb import pixel_array

# A few droplets that all land (0.1 s of extrusion, 0.6 s to settle), a 4 x 4 bed, a
# uniform external field and the magnetic force, the droplets' charge 10^4 times the
# assignment's and the pixels' 10^-4 times, so that every term moves the landing points.
DERIVATIVE_CASE = """
name = "derivatives"
scenario = "assignment"
set = ["bed.pixels = 4", "numerics.duration = 0.1", "numerics.settling_time = 0.6",
       "numerics.release_interval = 5", "physics.external_field = 'uniform'",
       "physics.lorentz = 'on'", "material.charge_density = [0.0, 10.0]",
       "fields.electric_field = [2000.0, -3000.0, 1000.0]",
       "fields.magnetic_field = [50.0, 100.0, -50.0]"]
[objective]
model = "full"
[parameters]
"arm.rates[0]" = [0.1, 0.3]
"arm.rates[1]" = [-0.3, -0.1]
"arm.rates[2]" = [8.0, 12.0]
"extrusion.velocity[1]" = [-1.6, -0.8]
"fields.electric_field[0]" = [-5e3, 5e3]
"fields.magnetic_field[1]" = [0.0, 200.0]
"bed.pixel_charge" = {bounds = [-2e-8, 0.0], start = -8e-9}
"""

# 40 droplets over a 3 x 3 bed of free charges.
SMALL_BED = """
name = "small-bed"
scenario = "assignment"
set = ["bed.pixels = 3", "numerics.duration = 0.2", "numerics.settling_time = 0.5",
       "numerics.release_interval = 5"]
[objective]
model = "full"
[parameters]
{parameters}
[gradient]
{gradient}
"""


def _write(tmp_path, text: str, name: str = "design.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _small_bed(tmp_path, parameters: str = '"bed.pixel_charge" = {bounds = [-1.6e-4, 0.0], '
               'start = -8e-5}', gradient: str = "", name: str = "small.toml"):
    return load_design(_write(tmp_path, SMALL_BED.format(parameters=parameters,
                                                         gradient=gradient), name))


def _made_by(design, x: np.ndarray) -> np.ndarray:
    """The landing points of design x, by the forward model of the design's problem."""
    count = design.scenario.droplet_count()
    return FullModelProblem(design, np.ones((count, 3))).landing(x)


@pytest.fixture(scope="module")
def derivative_case(tmp_path_factory):
    design = load_design(_write(tmp_path_factory.mktemp("derivatives"), DERIVATIVE_CASE))
    space = design.space
    rng = np.random.default_rng(0)
    x = space.lower + space.width * (0.25 + 0.5 * rng.random(space.size))
    target = _made_by(design, space.lower + space.width * (0.25 + 0.5 * rng.random(space.size)))
    problem = FullModelProblem(design, target)
    return design, x, problem, Derivatives(problem).jacobians(x[None])


def test_the_sensitivity_driver_lands_the_droplets_where_the_forward_driver_does(
        derivative_case):
    design, x, problem, found = derivative_case
    outcome = problem.outcome(x)
    assert (outcome.status == 0).all()  # every droplet lands
    np.testing.assert_array_equal(found.landing[0], outcome.final[:, :3])
    np.testing.assert_array_equal(found.flight_time[0], outcome.flight_time)
    assert (found.jacobian[0, :, 1] == 0).all()  # they stay on y = 0


@pytest.mark.parametrize("name", ["arm.rates[0]", "arm.rates[1]", "arm.rates[2]",
                                  "extrusion.velocity[1]", "bed.pixel_charge[1][2]",
                                  "fields.electric_field[0]", "fields.magnetic_field[1]"])
def test_derivatives_match_central_differences(derivative_case, name):
    """Pi's gradient to 1e-6 (relative), the landing points' and the landing times' to
    1e-5 and 1e-4, at the best of four difference steps (1e-3 .. 1e-6 of the box: the
    adaptive steps make the computed function smooth only piecewise, and small steps
    meet rounding)."""
    design, x, problem, found = derivative_case
    j = design.space.names.index(name)
    target = problem.target
    _, _, gradient = cost_gradient(found.landing[0], found.jacobian[0], target, "pi")
    errors = {"pi": [], "landing": [], "time": []}
    for relative in (1e-3, 1e-4, 1e-5, 1e-6):
        step = relative * design.space.width[j]
        up, down = x.copy(), x.copy()
        up[j] += step
        down[j] -= step
        a, b = problem.outcome(up), problem.outcome(down)
        landing = (a.final[:, :3] - b.final[:, :3]) / (2 * step)
        time = (a.flight_time - b.flight_time) / (2 * step)
        pi = (cost(a.final[:, :3], target) - cost(b.final[:, :3], target)) / (2 * step)
        exact = found.jacobian[0, :, :, j]
        errors["landing"].append(np.linalg.norm(landing - exact) / np.linalg.norm(exact))
        errors["time"].append(np.linalg.norm(time - found.dflight_time[0, :, j])
                              / np.linalg.norm(found.dflight_time[0, :, j]))
        errors["pi"].append(abs(pi - gradient[j]) / abs(gradient[j]))
    assert min(errors["pi"]) < 1e-6, errors
    assert min(errors["landing"]) < 1e-5, errors
    assert min(errors["time"]) < 1e-4, errors


def test_squares_gradient_is_the_derivative_of_squares(derivative_case):
    design, x, problem, found = derivative_case
    target = problem.target
    count = target.shape[0]
    total = np.linalg.norm(target, axis=1).sum()
    _, value, gradient = cost_gradient(found.landing[0], found.jacobian[0], target, "squares")
    miss = found.landing[0] - target
    assert value == pytest.approx(count * np.sum(miss**2) / total**2, rel=1e-14)
    direction = np.random.default_rng(3).standard_normal(design.space.size) * design.space.width
    chain = 2 * count * np.sum(miss * (found.jacobian[0] @ direction)) / total**2
    assert gradient @ direction == pytest.approx(chain, rel=1e-12)


def test_a_charge_table_design_and_its_pixels(tmp_path):
    design = _small_bed(tmp_path)
    space = design.space
    assert space.size == 9 and space.names[0] == "bed.pixel_charge[0][0]"
    assert space.names[5] == "bed.pixel_charge[1][2]" and space.scalar_columns.size == 0
    x = -1e-5 * np.arange(1, 10)
    sc = space.apply(design.scenario, x)
    assert sc.bed.pixel_charge[1][2] == x[5]
    # pixel (z, x) = (1, 2) is the pixel order's 1 + 2 n
    assert sc.pixel_charges()[1 + 2 * 3] == x[5]
    # the pixels the derivatives use (zero charges kept) are those of the forward model
    from robotprint.design.sensitivity import _pixels

    positions, weights = _pixels(sc)
    forward = pixel_array(sc)
    np.testing.assert_array_equal(positions.T, forward[:3])
    np.testing.assert_array_equal(weights, forward[3])


def test_a_target_from_a_random_charge_table_is_recovered(tmp_path):
    """From a uniform start (every pixel -8e-5 C), the gradient optimizer matches a target
    made by a random table of charges to Pi < 1e-6."""
    design = _small_bed(tmp_path, gradient='starts = 1\nmax_iterations = 40\n'
                        'method = "least_squares"\ntolerance = 1e-7')
    truth = -1.6e-4 * (0.2 + 0.6 * np.random.default_rng(7).random(design.space.size))
    target = _made_by(design, truth)
    result = rp.optimize(design, target, optimizer="gradient", seed=0)
    assert result.cost_before_refinement > 1e-3  # the uniform start is far from it
    assert result.cost < 1e-6
    found = np.array([result.design[n] for n in design.space.names])
    assert np.max(np.abs(found - truth)) < 0.05 * 1.6e-4


def test_the_quasi_newton_method_lowers_pi(tmp_path):
    design = _small_bed(tmp_path, gradient="starts = 1\nmax_iterations = 8")
    truth = -1.6e-4 * (0.2 + 0.6 * np.random.default_rng(7).random(design.space.size))
    result = rp.optimize(design, _made_by(design, truth), optimizer="gradient", seed=0)
    start = result.gradient.starts[0]
    assert start.cost_after < 0.2 * start.cost_before
    assert result.cost == pytest.approx(start.cost_after, rel=1e-12)


def test_a_total_charge_limit_holds(tmp_path):
    design = _small_bed(tmp_path, parameters='"bed.pixel_charge" = {bounds = [-1.6e-4, 0.0], '
                        'start = -5e-5, total = 5e-4}', gradient="starts = 1\nmax_iterations = 8")
    truth = np.full(design.space.size, -1e-4)  # 9e-4 C in all: beyond the limit
    result = rp.optimize(design, _made_by(design, truth), optimizer="gradient", seed=0)
    found = np.array([result.design[n] for n in design.space.names])
    assert np.abs(found).sum() <= 5e-4 * (1 + 1e-9)
    assert result.cost < result.gradient.starts[0].cost_before


def test_a_relaxed_mask_is_rounded_and_evaluated_again(tmp_path):
    design = _small_bed(tmp_path, parameters='"bed.pixel_mask" = {bounds = [0.0, 1.0], '
                        'start = 0.5}', gradient="starts = 1\nmax_iterations = 6")
    mask = np.array([1, 0, 1, 0, 1, 0, 1, 1, 0], dtype=float)
    result = rp.optimize(design, _made_by(design, mask), optimizer="gradient", seed=0)
    found = np.array([result.design[n] for n in design.space.names])
    assert set(found.tolist()) <= {0.0, 1.0}
    assert result.cost == pytest.approx(cost(_made_by(design, found), result.problem.target),
                                        rel=1e-12)
    assert result.cost_relaxed is not None


def test_a_mask_and_its_charge_together(tmp_path):
    """d/dQ of the charge that a relaxed mask multiplies, against a difference."""
    design = _small_bed(tmp_path, parameters='"bed.pixel_mask" = {bounds = [0.0, 1.0]}\n'
                        '"bed.pixel_charge" = [-1.6e-4, -1e-5]')
    space = design.space
    assert space.names[-1] == "bed.pixel_charge" and space.size == 10
    x = np.concatenate([np.linspace(0.1, 0.9, 9), [-8e-5]])
    sc = space.apply(design.scenario, x)
    np.testing.assert_allclose(sc.pixel_charges(), -8e-5 * np.linspace(0.1, 0.9, 9).reshape(
        3, 3).ravel(order="F"), rtol=1e-15)
    target = _made_by(design, np.concatenate([np.full(9, 0.5), [-6e-5]]))
    problem = FullModelProblem(design, target)
    found = Derivatives(problem).jacobians(x[None])
    for j in (9, 4):  # the charge, and one pixel's mask value
        errors = []
        for relative in (1e-3, 1e-4, 1e-5, 1e-6):
            h = relative * space.width[j]
            up, down = x.copy(), x.copy()
            up[j] += h
            down[j] -= h
            difference = (problem.landing(up) - problem.landing(down)) / (2 * h)
            exact = found.jacobian[0, :, :, j]
            errors.append(np.linalg.norm(difference - exact) / np.linalg.norm(exact))
        assert min(errors) < 1e-5, errors


def test_a_spent_least_squares_start_counts_what_it_evaluated():
    """Near a minimum, more damping can leave a trial step the same bits as the trial
    before; that one is not evaluated again, and the message says how many were. The
    stand-in model lands one droplet at (1 + r1(u), r2(u), 0) against the target (1, 0, 0)
    with r1 = a + b u + c u^2, r2 = 0.3 (u - 0.5), which repeats a trial at its 8th."""
    from types import SimpleNamespace

    a, b, c = -0.3856039888321028, 4.099390411649058, -1.9955840204598405

    class Stand:
        evaluations = 0
        target = np.array([[1.0, 0.0, 0.0]])

        def jacobians(self, x):
            u = x[0, 0]
            landing = np.array([[[1.0 + a + b * u + c * u * u, 0.3 * (u - 0.5), 0.0]]])
            slope = np.array([[[[b + 2.0 * c * u], [0.3], [0.0]]]])
            return SimpleNamespace(landing=landing, jacobian=slope)

    space = SimpleNamespace(lower=np.zeros(1), width=np.ones(1), size=1)
    designs = []

    def run(budget):
        seen = {"count": 0, "iteration": 0}

        def note(x, pi, value):
            seen["count"] += 1
            designs.append(float(x[0]))

        stand = Stand()
        message = gradient_module._least_squares(
            stand, stand, space, SimpleNamespace(max_iterations=budget),
            np.array([0.64718951]), seen, note)
        return message, seen["count"]

    message, count = run(10)
    assert count == len(set(designs)) == 9  # the solver's 10, one step repeated
    assert message == ("gradient.max_iterations = 10 evaluations spent (the start and 9 trial "
                       "steps), 9 of them run: 1 step was the same as the one before, whose "
                       "evaluation served")
    designs.clear()
    assert run(6) == ("gradient.max_iterations = 6 evaluations spent", 6)


def test_the_hybrids_first_stage_hands_on_exact_costs_only(tmp_path):
    """With ``ga.prune`` the GA drops strings at a lower bound of their cost; the first
    stage's population, from which the gradient's starts are drawn, holds only designs
    whose costs are exact: each is recomputed here by a forward run."""
    design = _small_bed(tmp_path, parameters='"extrusion.velocity[1]" = [-1.6, -0.8]\n'
                        '"bed.pixel_charge" = {bounds = [-1.6e-4, 0.0], start = -8e-5}',
                        gradient='starts = 1\nmax_iterations = 1\n[hybrid]\nfirst = "ga"\n'
                        '[ga]\npopulation = 8\nparents = 2\ngenerations = 4\n'
                        'tolerance = 0.0\nprune = true')
    truth = np.concatenate([[-1.0], np.full(9, -6e-5)])
    target = _made_by(design, truth)
    out = tmp_path / "pruned"
    rp.optimize(design, target, optimizer="hybrid", seed=1, out=out)
    first = json.loads((out / "checkpoint.json").read_text())["first_stage"]
    history = np.genfromtxt(out / "first-stage.csv", delimiter=",", names=True)
    assert history["pruned"].sum() > 0  # the GA did drop strings
    assert 2 <= len(first["population"]) <= 8
    for x, value in zip(first["population"], first["costs"], strict=True):
        landing = rp.simulate(design.space.apply(design.scenario, np.array(x)))
        assert value == pytest.approx(rp.cost(landing.landing_position, target), rel=1e-12)


def test_the_hybrid_searches_the_scalars_then_the_gradient_all(tmp_path):
    design = _small_bed(tmp_path, parameters='"extrusion.velocity[1]" = [-1.6, -0.8]\n'
                        '"bed.pixel_charge" = {bounds = [-1.6e-4, 0.0], start = -8e-5}',
                        gradient='starts = 1\nmax_iterations = 5\n[hybrid]\nfirst = "ga"\n'
                        '[ga]\npopulation = 8\nparents = 2\ngenerations = 3\ntolerance = 0.0')
    truth = np.concatenate([[-1.0], np.full(9, -6e-5)])
    out = tmp_path / "hybrid"
    result = rp.optimize(design, _made_by(design, truth), optimizer="hybrid", seed=1, out=out)
    assert result.cost < result.cost_before_refinement
    for name in ("best.json", "top.csv", "history.csv", "first-stage.csv", "convergence.png",
                 "pattern.png", "charges.png", "checkpoint.json"):
        assert (out / name).is_file(), name
    first = np.genfromtxt(out / "first-stage.csv", delimiter=",", names=True)
    assert first["generation"].tolist() == [1, 2, 3]
    # resumed when done, it ends with the same best; a checkpoint whose first stage is not
    # the one its gradient starts came from is refused before the run, the record kept
    again = rp.optimize(design, _made_by(design, truth), optimizer="hybrid", seed=1, out=out,
                        resume=True)
    assert again.cost == result.cost
    # its rate counts this call's designs (none), not the checkpoint's
    assert result.designs_per_second * result.wall_time == pytest.approx(result.evaluations)
    assert again.evaluations == result.evaluations and again.designs_per_second == 0.0
    manifest = (out / "manifest.json").read_text()
    held = json.loads((out / "checkpoint.json").read_text())
    first = held["first_stage"]
    for changed, words in (({"population": [d[:-1] for d in first["population"]]},
                            "first_stage's population must be a table of finite designs"),
                           ({"costs": first["costs"][:-1]},
                            "first_stage's costs do not fit its population"),
                           ({"population": [[v * 1.01 for v in d] for d in first["population"]]},
                            "its starts are not this run's"),
                           ({"costs": [10**400] * len(first["costs"])}, "too large"),
                           (None, "holds no first stage")):
        broken = {**held, "first_stage": None if changed is None else {**first, **changed}}
        (out / "checkpoint.json").write_text(json.dumps(broken))
        with pytest.raises(rp.InputError, match=f"{words}.*without resume=True$"):
            rp.optimize(design, _made_by(design, truth), optimizer="hybrid", seed=1, out=out,
                        resume=True)
        assert (out / "manifest.json").read_text() == manifest
    wider = {**held, "starts": [s + [0.0] for s in held["starts"]],
             "first_stage": {**first, "population": [d + [0.0] for d in first["population"]]}}
    (out / "checkpoint.json").write_text(json.dumps(wider))
    with pytest.raises(rp.InputError, match="its starts have 11 parameters, the design 10"):
        rp.optimize(design, _made_by(design, truth), optimizer="hybrid", seed=1, out=out,
                    resume=True)


def test_a_hybrid_resumed_in_its_first_stage_checks_that_stage_first(tmp_path, monkeypatch):
    """Stopped after its GA stage, a hybrid resumes from the GA's checkpoint to the same
    best; one whose designs leave the first stage's bounds is refused before the run, with
    the folder's record kept."""
    design = _small_bed(tmp_path, parameters='"extrusion.velocity[1]" = [-1.6, -0.8]\n'
                        '"bed.pixel_charge" = {bounds = [-1.6e-4, 0.0], start = -8e-5}',
                        gradient='starts = 1\nmax_iterations = 3\n[hybrid]\nfirst = "ga"\n'
                        '[ga]\npopulation = 8\nparents = 2\ngenerations = 2\ntolerance = 0.0')
    target = _made_by(design, np.concatenate([[-1.0], np.full(9, -6e-5)]))
    whole = rp.optimize(design, target, optimizer="hybrid", seed=2, out=tmp_path / "whole")
    original = gradient_module.run_gradient

    def stop(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(gradient_module, "run_gradient", stop)
    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        rp.optimize(design, target, optimizer="hybrid", seed=2, out=out)
    monkeypatch.setattr(gradient_module, "run_gradient", original)
    held = json.loads((out / "checkpoint.json").read_text())
    assert held.get("kind") != "gradient" and held["generation"] == 2  # the GA's
    manifest = (out / "manifest.json").read_text()
    outside = [[-2.0, *d[1:]] for d in held["population"]]  # the bounds are [-1.6, -0.8]
    (out / "checkpoint.json").write_text(json.dumps({**held, "population": outside}))
    with pytest.raises(rp.InputError, match="outside the design's bounds.*resume=True$"):
        rp.optimize(design, target, optimizer="hybrid", seed=2, out=out, resume=True)
    assert (out / "manifest.json").read_text() == manifest
    (out / "checkpoint.json").write_text(json.dumps(held))
    resumed = rp.optimize(design, target, optimizer="hybrid", seed=2, out=out, resume=True)
    assert resumed.cost == whole.cost


def test_an_interrupted_gradient_run_resumes_to_the_same_best(tmp_path, monkeypatch):
    design = _small_bed(tmp_path, gradient="starts = 2\nmax_iterations = 4")
    target = _made_by(design, np.full(design.space.size, -1e-4))
    whole = rp.optimize(design, target, optimizer="gradient", seed=5, out=tmp_path / "whole")
    original = gradient_module._one_start

    def stop_at_the_second(*args, **kwargs):
        if args[5] == 1:  # the start's index
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(gradient_module, "_one_start", stop_at_the_second)
    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        rp.optimize(design, target, optimizer="gradient", seed=5, out=out)
    held = json.loads((out / "checkpoint.json").read_text())
    assert held["kind"] == "gradient" and len(held["done"]) == 1
    # the folder says the run was interrupted, and no lock keeps the next one out
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"
    assert not (out / ".robotprint.lock").exists()
    monkeypatch.setattr(gradient_module, "_one_start", original)
    resumed = rp.optimize(design, target, optimizer="gradient", seed=5, out=out, resume=True)
    assert resumed.cost == whole.cost
    assert json.loads((out / "best.json").read_text()) == json.loads(
        (tmp_path / "whole" / "best.json").read_text())
    a = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "whole" / "history.csv", delimiter=",", names=True)
    for column in ("evaluation", "start", "pi", "best", "objective"):
        np.testing.assert_array_equal(a[column], b[column])
    # another seed's run is refused
    with pytest.raises(rp.InputError, match="holds another run"):
        rp.optimize(design, target, optimizer="gradient", seed=6, out=out, resume=True)
    # a checkpoint that is not this run's is refused before the run, as the run would
    # refuse it (its starts), in the Python arguments' words, and the folder keeps its record
    manifest = (out / "manifest.json").read_text()
    held = json.loads((out / "checkpoint.json").read_text())
    moved = [[s[0] * 0.5, *s[1:]] for s in held["starts"]]
    for broken, words in (({"evaluations": -1}, "evaluations do not add up"),
                          ({"starts": moved}, "its starts are not this run's")):
        (out / "checkpoint.json").write_text(json.dumps({**held, **broken}))
        with pytest.raises(rp.InputError, match=f"{words}.*without resume=True$"):
            rp.optimize(design, target, optimizer="gradient", seed=5, out=out, resume=True)
        assert (out / "manifest.json").read_text() == manifest


@pytest.mark.parametrize("parameters, words", [
    ('"bed.pixel_mask" = {bounds = [0.0, 2.0]}', "within [0, 1]"),
    ('"bed.pixel_charge" = {bounds = [-1e-4, 1e-4], total = 1e-3}', "must not change sign"),
    ('"bed.pixel_charge" = {bounds = [-1e-4, 0.0], start = 1.0}', "outside the bounds"),
    ('"bed.pixel_charge" = {bounds = [0.0, -1e-4]}', "low < high"),
    ('"bed.size" = {bounds = [0.1, 1.0]}', "only bed.pixel_charge and bed.pixel_mask"),
    ('"bed.pixel_mask" = [0.0, 1.0]', "the mask is a table"),
    ('"bed.pixel_mask" = {bounds = [0.0, 1.0], total = 1.0}', "belongs to bed.pixel_charge"),
])
def test_bad_table_parameters(tmp_path, parameters, words):
    with pytest.raises(rp.InputError, match=re.escape(words)):
        _small_bed(tmp_path, parameters=parameters)


def test_tables_need_the_full_model_and_a_bed_without_a_mask(tmp_path):
    text = SMALL_BED.format(parameters='"bed.pixel_charge" = {bounds = [-1e-4, 0.0]}',
                            gradient="")
    with pytest.raises(rp.InputError, match="freefall objective"):
        load_design(_write(tmp_path, text.replace('model = "full"', 'model = "freefall"')))
    with pytest.raises(rp.InputError, match="must not switch pixels off"):
        load_design(_write(tmp_path, text.replace('"numerics.release_interval = 5"',
                                                  '"numerics.release_interval = 5", '
                                                  '"bed.pattern = \'cross\'"')))


def test_derivatives_refuse_the_clamp_and_a_single_precision_field(tmp_path):
    for over, words in (("numerics.scheme = 'seed'", "landing clamp"),
                        ("numerics.field_precision = 'single'", "double-precision")):
        design = load_design(_write(tmp_path, SMALL_BED.format(
            parameters='"bed.pixel_charge" = {bounds = [-1e-4, 0.0]}', gradient="").replace(
            '"numerics.release_interval = 5"', f'"numerics.release_interval = 5", "{over}"')))
        with pytest.raises(rp.InputError, match=words):
            rp.optimize(design, _made_by(design, np.full(9, -5e-5)), optimizer="gradient")


def test_a_square_on_each_loop():
    """Loops of radius R about a drifting centre become squares of the same area."""
    count, per_loop = 400, 50
    phase = 2 * math.pi * np.arange(count) / per_loop
    centre = np.column_stack([0.001 * np.arange(count), np.zeros(count)])
    landing = np.zeros((count, 3))
    landing[:, 0] = centre[:, 0] + 0.1 * np.cos(phase)
    landing[:, 2] = centre[:, 1] + 0.1 * np.sin(phase)
    square = shape_pattern(landing, per_loop * 0.01, 0.01, "square")
    inner = slice(per_loop, count - per_loop)
    offset = (square[:, [0, 2]] - centre)[inner]
    half = 0.1 * math.sqrt(math.pi) / 2
    np.testing.assert_allclose(np.max(np.abs(offset), axis=1), half, rtol=1e-3)
    angle = np.arctan2(offset[:, 1], offset[:, 0])
    np.testing.assert_allclose(np.cos(angle - phase[inner]), 1.0, atol=1e-5)
    assert (square[:, 1] == 0).all()
    circle = shape_pattern(landing, per_loop * 0.01, 0.01, "circle")
    np.testing.assert_allclose(circle[inner], landing[inner], atol=1e-3 * 0.1)


def test_the_command_line_shapes_a_target_and_runs_the_gradient(tmp_path):
    over = ["--set", "bed.pixels=3", "--set", "numerics.duration=0.2", "--set",
            "numerics.settling_time=0.5", "--set", "numerics.release_interval=5"]
    target = tmp_path / "square.npz"

    def run(*args):
        return subprocess.run([sys.executable, "-m", "robotprint", *args],
                              capture_output=True, text=True, timeout=600)

    made = run("target", "assignment", *over, "--shape", "square", "--out", str(target))
    assert made.returncode == 0, made.stderr
    assert read_target_meta(target)["shape"] == "square"
    design = _write(tmp_path, SMALL_BED.format(
        parameters='"bed.pixel_charge" = {bounds = [-1.6e-4, 1.6e-4], start = -8e-5}',
        gradient="starts = 2\nmax_iterations = 2"))
    out = tmp_path / "out"
    done = run("optimize", str(design), "--target", str(target), "--optimizer", "gradient",
               "--out", str(out))
    assert done.returncode == 0, done.stderr
    best = json.loads((out / "best.json").read_text())
    assert best["optimizer"] == "gradient" and len(best["starts"]) == 2
    assert best["cost"] <= min(s["cost_before"] for s in best["starts"])
    assert best["total_charge"] > 0
    # the console names the Pi it started from as the first start's, not a refinement's
    assert (f"cost Pi = {best['cost']:.3e} (at the first start "
            f"{best['starts'][0]['cost_before']:.3e}); ") in done.stdout
    for name in ("top.csv", "history.csv", "convergence.png", "pattern.png", "charges.png"):
        assert (out / name).is_file(), name
    resumed = run("optimize", str(design), "--target", str(target), "--optimizer", "gradient",
                  "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert "2 of 2 gradient starts done" in resumed.stdout
    assert "every start had ended: the results are written again" in resumed.stdout
    assert json.loads((out / "best.json").read_text()) == best
    bad = run("target", "assignment", *over, "--shape", "star", "--out", str(tmp_path / "x.npz"))
    assert bad.returncode == 2 and "--shape: 'star' is not square | circle" in bad.stderr
    with pytest.raises(rp.InputError, match=r"^shape: 'star' is not square \| circle$"):
        rp.shaped_target(rp.load_scenario("example"), "star")  # Python's words, not --shape


def test_derivatives_refuse_interacting_droplets_and_a_free_softening(tmp_path):
    """Derivatives follow droplets that fly alone, at a fixed softening: the rest is
    refused (it would otherwise differentiate another model than the one scored)."""
    from robotprint.design.problem import FullModelProblem
    from robotprint.design.sensitivity import Derivatives

    charges = '"bed.pixel_charge" = {bounds = [-1e-4, 0.0]}'
    for over, extra, words in (
            ("physics.deposition = 'stack'", "", "physics.interactions"),
            ("physics.interactions = 'coulomb'", "", "physics.interactions"),
            ("bed.softening_length = 0.02", '\n"bed.softening_length" = [0.01, 0.05]',
             "bed.softening_length")):
        design = load_design(_write(tmp_path, SMALL_BED.format(
            parameters=charges + extra, gradient="").replace(
            '"numerics.release_interval = 5"', f'"numerics.release_interval = 5", "{over}"')))
        target = np.ones((design.scenario.release_times().size, 3))
        with pytest.raises(rp.InputError, match=re.escape(words)):
            Derivatives(FullModelProblem(design, target))
        # before anything is written: the hybrid before its first stage (it ran its GA
        # and left a checkpoint behind, then was refused)
        for optimizer in ("gradient", "hybrid"):
            out = tmp_path / f"out-{optimizer}"
            with pytest.raises(rp.InputError, match=re.escape(words)):
                rp.optimize(design, target, optimizer=optimizer, out=out)
            assert not out.exists()
    np.savez(tmp_path / "target.npz", landing_position=target)
    refused = subprocess.run([sys.executable, "-m", "robotprint", "optimize",
                              str(tmp_path / "design.toml"), "--target",
                              str(tmp_path / "target.npz"), "--optimizer", "hybrid", "--out",
                              str(tmp_path / "cli")], capture_output=True, text=True,
                             timeout=600)
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [
        "robotprint: error: parameters.bed.softening_length: has no derivative here; fix it, "
        "or use the ga or cma optimizer"]
    assert not (tmp_path / "cli").exists()


_GRADIENT_BITS_SCRIPT = '''
import numpy as np
import robotprint as rp
from robotprint.design.problem import FullModelProblem
from robotprint.design.space import load_design
design = load_design(__DESIGN__)
count = design.scenario.droplet_count()
truth = -1.6e-4 * (0.2 + 0.6 * np.random.default_rng(7).random(design.space.size))
target = FullModelProblem(design, np.ones((count, 3))).landing(truth)
target[:, [0, 2]] += 1e-3 * np.random.default_rng(0).standard_normal((count, 2))
result = rp.optimize(design, target, optimizer="gradient", seed=0)
print([float(v).hex() for v in result.design.values()], float(result.cost).hex(),
      result.gradient.starts[0].evaluations)
'''


@pytest.mark.skipif(not ON_X86_64_LINUX, reason="OpenBLAS's names of x86-64 kernels")
def test_gradient_least_squares_is_the_same_bits_whatever_blas_kernels_the_cpu_gets(tmp_path):
    """The bed's charges by least squares with the exact Jacobian, on a target it cannot
    reach (so that it takes every step it is given): the same bits under each of
    OpenBLAS's kernel choices. Through SciPy's least_squares, Nehalem's and Sandy
    Bridge's kernels each moved the design from the 7th digit on."""
    design = tmp_path / "small.toml"
    design.write_text(SMALL_BED.replace("bed.pixels = 3", "bed.pixels = 4").format(
        parameters='"bed.pixel_charge" = {bounds = [-1.6e-4, 0.0], start = -8e-5}',
        gradient='starts = 1\nmax_iterations = 30\nmethod = "least_squares"'))
    outputs = outputs_under_each_blas_kernel(
        _GRADIENT_BITS_SCRIPT.replace("__DESIGN__", repr(str(design))))
    assert outputs["default"].count("\n") == 1
    assert outputs["default"].split()[-1] == "30"  # every evaluation was taken
    assert len(set(outputs.values())) == 1, outputs


def test_a_least_squares_run_checkpointed_by_scipys_solver_is_another_run(tmp_path):
    """Since the gradient's least squares runs the project's own solver, a run saved by
    SciPy's (the identity as it was: design, target, seed, optimizer) is not resumed
    with the other solver's steps; runs by L-BFGS-B keep their identity."""
    import hashlib

    from robotprint.design.optimize import run_identity

    squares = _small_bed(tmp_path, gradient='method = "least_squares"', name="s.toml")
    quasi_newton = _small_bed(tmp_path, name="q.toml")
    points = np.ones((squares.scenario.droplet_count(), 3))

    def before(design, optimizer):
        text = (design.digest(stopping=True) + hashlib.sha256(points.tobytes()).hexdigest()
                + "0" + optimizer)
        return hashlib.sha256(text.encode()).hexdigest()

    for optimizer in ("gradient", "hybrid"):
        assert run_identity(squares, points, 0, optimizer) != before(squares, optimizer)
        assert run_identity(quasi_newton, points, 0, optimizer) == before(quasi_newton,
                                                                           optimizer)
