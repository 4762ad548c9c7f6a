"""Two behaviours the input layer once had to work around, now held by the core."""

from __future__ import annotations

import numpy as np

import robotprint as rp
from robotprint.integrate import bed_coolable
from robotprint.integrate.status import FAILED


def test_a_landing_too_hot_to_follow_is_reported_not_nan(small):
    """Hitting the bed at absurd speed heats the droplet to ~1e7 K, where the on-bed
    cooling cannot be followed at any affordable step: such droplets are failed, and
    nothing in the result is NaN."""
    sc = small.with_overrides({"numerics.duration": 0.01, "bed.pixel_charge": -1e10})
    result = rp.simulate(sc)
    assert np.isfinite(result.landing_temperature).all()
    assert result.landing_temperature.max() > 1e6
    assert (result.status == FAILED).all()
    for values in result.arrays().values():
        assert np.isfinite(values).all()
    ordinary = rp.simulate(small.with_overrides({"numerics.duration": 0.01}))
    assert ordinary.landed.all() and np.isfinite(ordinary.final_temperature).all()
    # the public check (what the many-body path uses) is the driver's rule
    for run, expected in ((result, False), (ordinary, True)):
        fine = bed_coolable(run.model, run.landing_temperature, run.landing_position)
        assert (fine == expected).all()


def test_the_seed_scheme_may_step_past_a_short_limit_and_the_result_still_reads(small):
    """The printed algorithm checks the time limit at the start of a step, so a droplet
    may fly one step dt past it; the result's states at the end of the run are its last."""
    sc = small.with_overrides({"numerics.duration": 0.01, "numerics.scheme": "seed",
                               "extrusion.velocity": [0.0, 5.0, 0.0],
                               "numerics.settling_time": 0.002})
    result = rp.simulate(sc)
    limit = sc.end_time() - result.release_time
    assert (result.flight_time <= limit + sc.numerics.dt + 1e-15).all()
    present, theta = result.temperatures_at(sc.end_time())
    assert present.all() and np.isfinite(theta).all()
    np.testing.assert_array_equal(result.positions_at(sc.end_time())[1],
                                  result.landing_position)
