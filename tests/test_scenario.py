"""Scenarios: validation, TOML round trip, overrides, presets."""

from __future__ import annotations

import math
import pickle
import re

import numpy as np
import pytest

import robotprint as rp
from robotprint.scenario import UnknownPresetError, parse_override


@pytest.mark.parametrize("name", rp.preset_names())
def test_presets_round_trip_through_toml(name, tmp_path):
    sc = rp.load_scenario(name)
    path = tmp_path / "s.toml"
    path.write_text(sc.to_toml())
    assert rp.load_scenario(path) == sc


def test_scenario_toml_is_written_as_the_presets_are_and_reads_back_to_the_bit(tmp_path):
    """A vector a line, a pixel table a row a line, the fields not set named in a comment;
    awkward values (the last bits of a sum, 1e-300, -0.0, a quote, a backslash and a
    non-ASCII letter in the description) come back unchanged through the standard
    library's TOML reader and the loader."""
    import tomllib

    table = [[(0.1 + 0.2) * (i - j) * 1e-5 for j in range(3)] for i in range(3)]
    table[0][0], table[2][2] = -0.0, 1e-300
    sc = rp.load_scenario("assignment").with_overrides({
        "bed.pixels": 3, "bed.pixel_charge": table,
        "description": 'a "quoted" \\ path, \u03a0 = 0.1 + 0.2'})
    text = sc.to_toml()
    lines = text.splitlines()
    assert "rates = [0.2, -0.2, 10.0]" in lines
    assert lines.index("# not set: pattern, pixel_mask, deposit_charge_decay") > lines.index(
        "[bed]") and "# not set: contact_depth" in lines
    row = lines.index("pixel_charge = [")
    assert lines[row + 1:row + 5] == [f"    {table[i]!r}," for i in range(3)] + ["]"]
    read = tomllib.loads(text)
    assert read == sc.to_dict()
    assert math.copysign(1.0, read["bed"]["pixel_charge"][0][0]) == -1.0
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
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
    # the line says what is allowed: the section's keys, and the nearest of them
    arm_keys = "(keys: base, link_lengths, initial_angles, rates)"
    with pytest.raises(rp.InputError, match=re.escape(f"arm.colour: unknown key {arm_keys}")):
        rp.load_scenario(path)
    path.write_text("[arm]\nratez = [1, 2, 3]\n")
    with pytest.raises(rp.InputError, match=re.escape(
            f"arm.ratez: unknown key; did you mean rates? {arm_keys}")):
        rp.load_scenario(path)
    path.write_text("[colour]\nx = 1\n")
    with pytest.raises(rp.InputError, match=r"colour: unknown key \(keys: name, description, "
                       r"arm, extrusion, .*numerics"):
        rp.load_scenario(path)


def test_a_pattern_and_a_mask_in_one_call_are_refused_as_in_one_file(assignment):
    """bed.pattern and bed.pixel_mask are two ways to give one layout: both in one TOML
    file is refused, and so is both in one with_overrides or replace (the last given
    silently won); one after the other, the later replaces the earlier."""
    mask = [[True] * 10 for _ in range(10)]
    refusal = re.escape("bed.pattern: give bed.pattern or bed.pixel_mask, not both")
    for call in (lambda: assignment.with_overrides({"bed.pattern": "all", "bed.pixel_mask": mask}),
                 lambda: assignment.with_overrides({"bed.pixel_mask": mask, "bed.pattern": "all"}),
                 lambda: assignment.replace(bed={"pixel_mask": mask, "pattern": "cross"})):
        with pytest.raises(rp.InputError, match=refusal):
            call()
    # one of the two given as None is no layout: the other, given, is kept
    diagonal = [[i == j for j in range(10)] for i in range(10)]
    for layout in (assignment.with_overrides({"bed.pixel_mask": diagonal, "bed.pattern": None}),
                   assignment.with_overrides({"bed.pattern": None, "bed.pixel_mask": diagonal}),
                   assignment.replace(bed={"pixel_mask": diagonal, "pattern": None})):
        assert np.count_nonzero(layout.pixel_charges()) == 10
    with pytest.raises(rp.InputError, match=re.escape("arm.ratez: unknown key; did you mean "
                                                      "rates? (keys: base, link_lengths")):
        assignment.replace(arm={"ratez": 1.0})
    crossed = assignment.replace(bed={"pattern": "cross"})
    assert crossed.with_overrides({"bed.pixel_mask": mask}).bed.pattern is None
    assert crossed.with_overrides({"bed.pixel_mask": mask}).pixel_charges().size == 100
    assert np.count_nonzero(crossed.pixel_charges()) == 36


def test_broken_toml_and_missing_files(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[arm\nrates = 1")
    with pytest.raises(rp.InputError, match="not valid TOML"):
        rp.load_scenario(path)
    with pytest.raises(rp.InputError, match="neither a file nor a preset"):
        rp.load_scenario("no-such-preset")


def test_an_unknown_preset_error_crosses_processes_whole():
    """A worker's error is pickled back: same type, fields, message and notes (the default
    pickling called __init__ with the message alone and failed)."""
    with pytest.raises(UnknownPresetError) as raised:
        rp.load_scenario("no-such-preset")
    raised.value.add_note("while loading a design")
    for error in (raised.value, UnknownPresetError("x", "design", ("scenario", "design"))):
        again = pickle.loads(pickle.dumps(error))
        assert type(again) is UnknownPresetError
        assert (again.name, again.kind, again.kinds, str(again)) == (
            error.name, error.kind, error.kinds, str(error))
        assert getattr(again, "__notes__", None) == getattr(error, "__notes__", None)
    assert "scenario presets: " in str(again) and "design presets: " in str(again)


def test_initial_angles_default_is_pi_over_two():
    assert rp.load_scenario("assignment").arm.initial_angles[0] == math.pi / 2


def test_docs_list_every_scenario_field():
    from pathlib import Path

    from robotprint.scenario import field_reference

    docs = Path(__file__).resolve().parents[1] / "docs" / "scenario.md"
    assert docs.read_text().endswith(field_reference()), "regenerate docs/scenario.md"


# ---- bed patterns and Scenario.replace -------------------------------------------------------
def test_pattern_cross_is_the_example_presets_hand_written_mask():
    import tomllib
    from importlib import resources

    text = (resources.files("robotprint") / "presets" / "example.toml").read_text()
    mask = tomllib.loads(text)["bed"]["pixel_mask"]
    sc = rp.load_scenario("example").with_overrides({"bed.pattern": "cross"})
    assert sc.bed.pixel_mask == mask and sc.bed.pattern == "cross"
    np.testing.assert_array_equal(sc.pixel_charges(), rp.load_scenario("example").pixel_charges())


@pytest.mark.parametrize("pattern, n, on", [
    ("all", 10, 100), ("checkerboard", 10, 50), ("checkerboard", 5, 13), ("cross", 10, 36),
    ("cross", 5, 9), ("border", 10, 36), ("border", 1, 1), ("diagonal", 10, 20),
    ("diagonal", 5, 9), ("ring", 10, 36), ("ring", 1, 1),
])
def test_bed_patterns_switch_on_the_documented_pixels(assignment, pattern, n, on):
    sc = assignment.replace(bed={"pattern": pattern, "pixels": n})
    mask = np.array(sc.bed.pixel_mask)
    assert mask.shape == (n, n) and int(mask.sum()) == on
    assert np.count_nonzero(sc.pixel_charges()) == on
    assert np.array_equal(mask, mask.T)  # every shorthand is symmetric in x and z
    if pattern == "checkerboard":
        assert mask[0, 0] and not mask[0, 1]


def test_pattern_and_mask_are_one_or_the_other(assignment, tmp_path):
    path = tmp_path / "both.toml"
    path.write_text("[bed]\npattern = 'ring'\npixel_mask = " + str([[True] * 10] * 10).lower()
                    + "\n")
    with pytest.raises(rp.InputError, match="give bed.pattern or bed.pixel_mask, not both"):
        rp.load_scenario(path)
    ring = assignment.with_overrides({"bed.pattern": "ring"})
    # an override of one replaces the other, and the TOML keeps the shorthand
    masked = ring.with_overrides({"bed.pixel_mask": [[True] * 10] * 10})
    assert masked.bed.pattern is None and np.count_nonzero(masked.pixel_charges()) == 100
    assert "pattern = \"ring\"" in ring.to_toml() and "pixel_mask" not in ring.to_toml()
    path.write_text(ring.to_toml())
    assert rp.load_scenario(path) == ring
    bigger = ring.with_overrides({"bed.pixels": 20})  # the mask follows the grid
    assert len(bigger.bed.pixel_mask) == 20


def test_replace_sets_fields_by_section_and_validates(assignment):
    sc = assignment.replace(arm={"rates": (1, 2, 3)}, numerics={"dt": 1e-4}, name="mine")
    assert sc == assignment.with_overrides(["arm.rates=[1, 2, 3]", "numerics.dt=1e-4",
                                            "name='mine'"])
    assert sc.arm.base == assignment.arm.base  # the fields not named keep their values
    table = np.full((10, 10), -1e-5)
    assert assignment.replace(bed={"pixel_charge": table}).pixel_charges().min() == -1e-5
    assert assignment.replace(arm={"rates": np.array([1.0, 2.0, 3.0])}).arm.rates == (1, 2, 3)
    with pytest.raises(rp.InputError, match="robot: unknown section"):
        assignment.replace(robot={"rates": (1, 2, 3)})
    with pytest.raises(rp.InputError, match="arm.speed: unknown key"):
        assignment.replace(arm={"speed": 1.0})
    with pytest.raises(rp.InputError, match="arm: give a mapping"):
        assignment.replace(arm=(1, 2, 3))
    with pytest.raises(rp.InputError, match="arm.rates\\[1\\]: must be a finite number"):
        assignment.replace(arm={"rates": (1.0, float("nan"), 3.0)})


def test_a_misspelled_override_names_the_nearest_section_or_key(assignment):
    """Before the last part of the key too (they said only "unknown key 'rate'")."""
    for override, words in (
            ("arm.rate[2]=12", "arm.rate[2]: unknown key 'rate'; did you mean rates? (keys: "
                               "base, link_lengths, initial_angles, rates)"),
            ("phyics.drag='off'", "phyics.drag: unknown section 'phyics'; did you mean "
                                  "physics? (sections: name, description, arm,"),
            ("arms=1", "arms: unknown section; did you mean arm?"),
            # the table's keys are the model's, the unset ones too (the data leaves them out)
            ("bed.patern.x=1", "bed.patern.x: unknown key 'patern'; did you mean pattern? "
                               "(keys: size, pixels, pixel_charge, pattern, pixel_mask,"),
            ("bed.pixel_mask[0][0]=false", "bed.pixel_mask[0][0]: bed.pixel_mask is not set, "
                                           "so it has no entries to set; give it whole")):
        with pytest.raises(rp.InputError, match=re.escape(words)):
            assignment.with_overrides([override])
    with pytest.raises(rp.InputError, match=re.escape("robot: unknown section (sections:")):
        assignment.replace(robot={"rates": (1, 2, 3)})


def test_an_override_must_name_a_field_not_a_section(assignment):
    with pytest.raises(rp.InputError, match="arm: names a whole section"):
        assignment.with_overrides(["arm={rates=[1,2,3]}"])
    with pytest.raises(rp.InputError, match="names a whole section"):
        assignment.with_overrides({"bed": {"pixels": 3}})
