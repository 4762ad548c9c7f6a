"""A user's submodel is first-class: every scheme, recording, batches, every executor."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from numba import njit

import robotprint as rp
import user_submodels  # noqa: F401  (registers lift, heater, gravity user-uniform)
from conftest import gravity_only
from robotprint.design.problem import FullModelProblem
from robotprint.design.space import load_design
from robotprint.freefall import freefall_landing
from robotprint.integrate import SCHEMES, Droplets, settings_for
from robotprint.physics.registry import SLOTS, choices


def test_a_registered_force_runs_with_every_scheme_and_matches_the_closed_form(small):
    sc = gravity_only(small, **{"physics.lift": "constant", "custom.lift": 3.0})
    weaker = gravity_only(small, **{"fields.gravity": [0.0, -9.81 + 3.0, 0.0]})
    exact = freefall_landing(weaker)
    for scheme in SCHEMES:
        res = rp.simulate(sc, scheme=scheme)
        assert res.landed.all()
        tolerance = 5e-3 if scheme == "seed" else 1e-11
        np.testing.assert_allclose(res.landing_position, exact, atol=tolerance)
    recorded = rp.simulate(sc, record_interval=0.01)
    np.testing.assert_array_equal(recorded.landing_position,
                                  rp.simulate(sc).landing_position)
    assert recorded.sample_count.min() > 3


def test_a_users_copy_of_a_builtin_law_gives_the_same_bits(assignment):
    sc = assignment.with_overrides({"numerics.duration": 0.2})
    mine = sc.with_overrides({"physics.gravity": "user-uniform"})
    for scheme in ("seed", "dopri5"):
        np.testing.assert_array_equal(rp.simulate(mine, scheme=scheme).landing_position,
                                      rp.simulate(sc, scheme=scheme).landing_position)


def test_a_registered_heat_term_in_flight_and_on_the_bed(small):
    sc = small.with_overrides({"physics.convection": "off", "physics.radiation": "off",
                               "physics.drag_heating": "off", "physics.conduction": "off",
                               "physics.heater": "constant", "custom.heating": 5.0})
    res = rp.simulate(sc)
    np.testing.assert_allclose(res.landing_temperature, 400 + 5.0 * res.flight_time,
                               rtol=1e-12)
    on_bed = sc.end_time() - res.landing_time
    np.testing.assert_allclose(res.final_temperature, res.landing_temperature + 10.0 * on_bed,
                               rtol=1e-12)


def test_custom_parameters_default_override_and_refuse_strangers(small):
    assert small.custom == {}
    sc = small.with_overrides({"physics.lift": "constant"})
    assert sc.custom == {"lift": 2.0}
    assert sc.with_overrides({"custom.lift": 4.5}).custom["lift"] == 4.5
    with pytest.raises(rp.InputError, match="custom.heating: no selected submodel reads it"):
        sc.with_overrides({"custom.heating": 1.0})
    assert "constant" in choices("lift") and SLOTS["lift"].default == "off"


def test_a_custom_parameter_is_a_design_parameter_on_every_executor(tmp_path, small):
    path = tmp_path / "lift.toml"
    path.write_text("""
name = "lift"
scenario = "assignment"
set = ["numerics.duration = 0.05", "numerics.settling_time = 0.5",
       "numerics.scheme = 'seed'", "physics.lift = 'constant'"]
[objective]
model = "full"
[parameters]
"custom.lift" = [0.0, 6.0]
"arm.rates[2]" = [8.0, 12.0]
""")
    design = load_design(path)
    truth = design.space.apply(design.scenario, np.array([2.5, 10.0]))
    target = rp.simulate(truth).landing_position
    problem = FullModelProblem(design, target)
    assert not problem.fast
    x = np.array([[2.5, 10.0], [1.0, 9.0], [5.0, 11.5]])
    costs = problem.evaluate(x)
    assert costs[0] == 0.0 and (costs[1:] > 1e-3).all()
    for i, row in enumerate(x):  # the batch equals one design at a time
        alone = rp.simulate(design.space.apply(design.scenario, row)).landing_position
        assert costs[i] == pytest.approx(rp.cost(alone, target), rel=1e-15)
    for executor in ("processes", "dask"):
        result = rp.optimize(design.with_settings(ga={"population": 8, "parents": 2,
                                                      "generations": 2, "tolerance": 0.0},
                                                  refine={"enabled": False}),
                             target, seed=1, executor=executor, workers=2)
        serial = rp.optimize(design.with_settings(ga={"population": 8, "parents": 2,
                                                      "generations": 2, "tolerance": 0.0},
                                                  refine={"enabled": False}),
                             target, seed=1, executor="serial")
        assert result.design == serial.design and result.cost == serial.cost, executor


def test_registration_errors_are_clear():
    def plain(x, y, z, vx, vy, vz, p):
        return 0.0, 0.0, 0.0

    with pytest.raises(rp.InputError, match="compiled with numba.njit"):
        rp.register_force("extra", "plain", plain, lambda s, d: [], 0)

    @njit
    def short(x, y, z, p):
        return 0.0, 0.0, 0.0

    with pytest.raises(rp.InputError, match="takes 7 arguments"):
        rp.register_force("extra", "short", short, lambda s, d: [], 0)
    with pytest.raises(rp.InputError, match="already registered"):
        rp.register_force("lift", "constant", user_submodels.lift, user_submodels.pack_lift, 1)
    with pytest.raises(rp.InputError, match="size must be"):
        rp.register_force("extra", "bad-size", user_submodels.lift, user_submodels.pack_lift, -1)
    with pytest.raises(rp.InputError, match="'off' is reserved"):
        rp.register_force("extra", "off", user_submodels.lift, user_submodels.pack_lift, 1)


def test_a_pack_of_the_wrong_size_is_refused(small):
    rp.register_force("wrong", "size", user_submodels.lift, lambda s, d: [1.0, 2.0], 1,
                      replace=True)
    try:
        with pytest.raises(rp.InputError, match="returned 2 parameters, its size is 1"):
            rp.simulate(small.with_overrides({"physics.wrong": "size"}))
    finally:
        from robotprint.physics.registry import unregister

        unregister("wrong", "size")


def test_a_model_keeping_to_the_defaults_compiles_their_laws_only(assignment):
    """The kernels of a scenario that keeps each slot to its default or off carry those
    laws only; a design (heat terms packed off) shares them, and so does a scenario after
    a registration it does not choose; any other choice compiles every registered law."""
    from robotprint.integrate.compose import source
    from robotprint.physics.model import Model, pack
    from robotprint.physics.registry import composition, unregister

    def laws(composition):  # the composed block's list of the laws it calls
        block = source(composition).split("# >>> composed model", 1)[1]
        return block.split("@compiled_only", 1)[0]

    plain = pack(assignment).composition
    called = laws(plain)
    assert "physics.drag = 'chow' | 'chow-seed-typo' (robotprint.physics.drag.chow)" in called
    assert "robotprint.physics.gravity.uniform" in called
    for left_out in ("lorentz", "magnetic", "external_field", "stokes", "whitaker", "user_"):
        assert left_out not in called
    assert pack(assignment, thermal=False).composition == plain
    assert pack(assignment.with_overrides({"physics.radiation": "off",
                                           "physics.drag": "chow-seed-typo",
                                           "physics.interactions": "coulomb"})
                ).composition == plain
    rp.register_force("gravity", "unused", user_submodels.lift, user_submodels.pack_lift, 1)
    try:
        assert pack(assignment).composition == plain
    finally:
        unregister("gravity", "unused")
    magnetic = assignment.with_overrides({"physics.magnetic": "gradient"})
    chosen = pack(magnetic)
    assert chosen.composition == composition() != plain
    everything = laws(chosen.composition)
    for law in ("magnetic.gradient", "lorentz.lorentz", "drag.stokes", "user_submodels.lift"):
        assert law in everything
    assert pack(magnetic, thermal=False).composition == chosen.composition
    with pytest.raises(rp.InputError, match="physics.magnetic: 'gradient' is not compiled"):
        pack(magnetic, laws=plain)
    with pytest.raises(ValueError, match="physics.magnetic: 'gradient' is not compiled"):
        Model(plain, chosen.arrays)


def test_kernels_of_the_defaults_give_the_bits_of_kernels_of_every_law(assignment):
    """The right-hand side compiled for the default laws alone equals the one carrying
    every registered law, in flight and on the bed."""
    from robotprint.integrate import bed_temperatures, derivatives
    from robotprint.physics.model import pack
    from robotprint.physics.registry import composition

    pruned, full = pack(assignment), pack(assignment, laws=composition())
    assert pruned.composition != full.composition
    rng = np.random.default_rng(3)
    states = np.column_stack([rng.uniform(-0.1, 0.1, (50, 3)) + [0.0, 0.2, 0.0],
                              rng.uniform(-2.0, 2.0, (50, 3)), rng.uniform(300, 500, 50)])
    first = derivatives(pruned, states)
    assert np.isfinite(first).all() and np.abs(first[:, 3:]).min() > 0.0
    np.testing.assert_array_equal(first, derivatives(full, states))
    theta, elapsed, where = states[:, 6], np.full(50, 0.3), states[:, :3] * [1.0, 0.0, 1.0]
    cooled = bed_temperatures(pruned, theta, elapsed, where)
    assert (cooled < theta).all()
    np.testing.assert_array_equal(cooled, bed_temperatures(full, theta, elapsed, where))


def test_a_scenario_choosing_an_option_unregistered_since_is_refused_by_name(assignment):
    from robotprint.physics.model import pack
    from robotprint.physics.registry import unregister

    rp.register_force("gravity", "gone", user_submodels.lift, user_submodels.pack_lift, 1)
    try:
        chooser = assignment.with_overrides({"physics.gravity": "gone"})
    finally:
        unregister("gravity", "gone")
    with pytest.raises(rp.InputError, match="physics.gravity: 'gone' is not registered"):
        pack(chooser)


@njit
def _compares_heights(x, y, z, vx, vy, vz, p):
    """A push below p[0] m: compiles for floats, not for complex numbers (y < p[0])."""
    if y < p[0]:
        return 1.0, 0.0, 0.0
    return 0.0, 0.0, 0.0


@njit
def _misspelt(x, y, z, vx, vy, vz, p):
    return x.imag_part, 0.0, 0.0


@njit
def _yields(x, y, z, vx, vy, vz, p):
    def pushes():  # a generator in a closure: Numba's UnsupportedError, not a typing one
        yield 1.0

    total = 0.0
    for push in pushes():
        total += push
    return total, 0.0, 0.0


@contextlib.contextmanager
def _chosen(scenario, slot: str, name: str, law, parameters: list[float]):
    """``scenario`` (0.01 s of extrusion) choosing a force law registered for the block
    only."""
    from robotprint.physics.registry import unregister

    rp.register_force(slot, name, law, lambda scenario, droplet: parameters, len(parameters))
    try:
        yield scenario.with_overrides({"numerics.duration": 0.01, f"physics.{slot}": name})
    finally:
        unregister(slot, name)


def test_a_law_that_does_not_compile_is_refused_by_name_before_the_kernels(assignment):
    """Numba's typing error would surface as a traceback through the composed kernel's
    generated source; the law is compiled alone first and refused in one line. The
    tangent driver calls the laws with complex numbers (complex-step derivatives): a law
    comparing heights compiles for the forward driver only."""
    from robotprint.integrate.compose import refuse_laws_that_do_not_compile
    from robotprint.integrate.sensitivities import Tangents, integrate_tangents
    from robotprint.physics.model import pack
    from robotprint.physics.registry import composition

    with _chosen(assignment, "push", "below", _compares_heights, [0.1]) as sc:
        laws = composition([sc.physics.model_dump()])
        refuse_laws_that_do_not_compile(laws, "driver")  # floats: compiles
        model = pack(sc)
        droplets = Droplets(np.array([[0.1, 0.2, 0.0, 0.0, -1.0, 0.0, 400.0]]), np.ones(1),
                            np.zeros(1, np.int64))
        with pytest.raises(rp.InputError, match=r"^physics.push = 'below': derivatives call "
                           r"the law with complex128 states and parameters, and it does not "
                           r"compile for them \(compare real parts.*; Numba: No "
                           r"implementation of function .*lt\(complex128, complex128\)$"):
            integrate_tangents(model, SCHEMES["rk4"], droplets, np.zeros((1, 7, 1)),
                               Tangents.none(model, 1), settings_for(sc.numerics))
    # broken for floats: through rp.simulate, and through the check itself (a construct
    # Numba does not support, not a typing error)
    for slot, name, law, word, call in (
            ("typo", "attribute", _misspelt, "imag_part", rp.simulate),
            ("gen", "closure", _yields, "yield",
             lambda sc: refuse_laws_that_do_not_compile(composition([sc.physics.model_dump()])))):
        with _chosen(assignment, slot, name, law, []) as sc, \
                pytest.raises(rp.InputError) as refused:
            call(sc)
        message = str(refused.value)
        assert message.startswith(f"physics.{slot} = '{name}': the law does not compile for "
                                  "float64 arguments; Numba: ")
        assert word in message and "\n" not in message and "\x1b" not in message
