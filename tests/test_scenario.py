"""Scenarios: validation, TOML round trip, overrides, presets."""

from __future__ import annotations

import math

import numpy as np
import pytest

import robotprint as rp
from robotprint.scenario import parse_override


@pytest.mark.parametrize("name", rp.preset_names())
def test_presets_round_trip_through_toml(name, tmp_path):
    sc = rp.load_scenario(name)
    path = tmp_path / "s.toml"
    path.write_text(sc.to_toml())
    assert rp.load_scenario(path) == sc


def test_assignment_reads_table_3_1_through_the_errata(assignment):
    assert assignment.bed.pixel_charge == -8e-5
    assert assignment.air.viscosity == 1.8e-5
    assert assignment.release_times().size == 3000
    assert assignment.numerics.total_steps == 3600
    np.testing.assert_allclose(assignment.release_times()[[0, -1]], [1e-3, 3.0])
    pos = assignment.pixel_positions()
    assert pos.shape == (100, 3) and np.all(pos[:, 1] == 0)
    np.testing.assert_allclose(np.unique(pos[:, 0]), np.linspace(-0.4, 0.4, 10))


def test_example_states_its_assumptions():
    sc = rp.load_scenario("example")
    assert sc.numerics.dt == 1e-4 and sc.numerics.duration == 1.0
    charges = sc.pixel_charges()
    assert 0 < np.count_nonzero(charges) < 100 and charges.min() == -1e-7


def test_overrides_set_fields_and_indices(assignment):
    sc = assignment.with_overrides(["arm.rates[0]=15.5", "numerics.scheme=seed",
                                    "bed.pixel_charge=-1e-5", "arm.base=[0, 1, 0]"])
    assert sc.arm.rates == (15.5, -0.2, 10.0)
    assert sc.numerics.scheme == "seed"
    assert sc.bed.pixel_charge == -1e-5
    assert sc.arm.base == (0.0, 1.0, 0.0)
    assert parse_override("a.b=[1, 2]") == ("a.b", [1, 2])


def test_pixel_tables_and_masks(assignment):
    table = np.arange(100, dtype=float).reshape(10, 10).tolist()
    mask = (np.arange(100).reshape(10, 10) % 2 == 0).tolist()
    sc = assignment.with_overrides({"bed.pixel_charge": table, "bed.pixel_mask": mask})
    charges = sc.pixel_charges()
    assert np.count_nonzero(charges) == 49  # even entries on, and entry 0 is zero
    pos = sc.pixel_positions()
    # table[z][x]: the pixel at the largest z and smallest x is table[9][0]
    i = np.flatnonzero((pos[:, 0] == pos[:, 0].min()) & (pos[:, 2] == pos[:, 2].max()))[0]
    assert charges[i] == 90.0


@pytest.mark.parametrize("override, field", [
    ({"droplet.radius": -1.0}, "droplet.radius"),
    ({"material.volume_fraction": 1.5}, "material.volume_fraction"),
    ({"numerics.dt": 0.0}, "numerics.dt"),
    ({"arm.rates": "fast"}, "arm.rates"),
    ({"arm.base": [0.0, -3.0, 0.0]}, "arm"),
    ({"physics.drag": "newton"}, "physics.drag"),
    ({"bed.pixel_mask": [[True]]}, "bed.pixel_mask"),
    ({"numerics.scheme": "euler"}, "numerics.scheme"),
])
def test_bad_values_name_their_field(assignment, override, field):
    with pytest.raises(rp.InputError) as err:
        assignment.with_overrides(override)
    message = str(err.value)
    assert field in message and "\n" not in message


def test_unknown_keys_and_sections_are_refused(assignment, tmp_path):
    with pytest.raises(rp.InputError, match="arm.speed: unknown key"):
        assignment.with_overrides({"arm.speed": 1.0})
    with pytest.raises(rp.InputError, match="unknown section"):
        assignment.with_overrides({"robot.rates": 1.0})
    path = tmp_path / "bad.toml"
    path.write_text("[arm]\nrates = [1, 2, 3]\ncolour = 'red'\n")
    with pytest.raises(rp.InputError, match="arm.colour: unknown key"):
        rp.load_scenario(path)


def test_broken_toml_and_missing_files(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[arm\nrates = 1")
    with pytest.raises(rp.InputError, match="not valid TOML"):
        rp.load_scenario(path)
    with pytest.raises(rp.InputError, match="neither a file nor a preset"):
        rp.load_scenario("no-such-preset")


def test_initial_angles_default_is_pi_over_two():
    assert rp.load_scenario("assignment").arm.initial_angles[0] == math.pi / 2


def test_docs_list_every_scenario_field():
    from pathlib import Path

    from robotprint.scenario import field_reference

    docs = Path(__file__).resolve().parents[1] / "docs" / "scenario.md"
    assert docs.read_text().endswith(field_reference()), "regenerate docs/scenario.md"
