"""The report end to end, rendered in a real headless browser; the tolerance study."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import robotprint as rp
from robotprint.tolerance import tolerance_study

BROWSER = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    proc = subprocess.run([sys.executable, "-m", "robotprint", "reproduce", "--quick",
                           "--out", str(out)], capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr
    (out / "stdout.txt").write_text(proc.stdout)
    return out


def test_report_files_and_numbers(quick_report):
    md = (quick_report / "report.md").read_text()
    # a quick run says so, at the top and on the terminal
    assert "Quick run" in md.split("##")[0]
    assert "reduced budgets" in (quick_report / "stdout.txt").read_text()
    # and its design search tells what it ran: no polish after the GA
    assert "no refinement after it (a quick run)" in md and "polished by" not in md
    # landing temperatures in words, with a table and a figure, Part 1 and section 2
    for what in ("the worked example", "Part 1"):
        assert f"### Landing temperatures ({what}" in md
    assert md.count("droplets that land reach the bed's plane at") == 4
    assert md.count("| min landing [K] |") == 2
    # the erratum E5 row gives the droplets' outcomes (its reading fails every droplet)
    (e5,) = [line for line in md.splitlines() if line.startswith("| E5:")]
    counts = dict((name, int(n)) for n, name in re.findall(
        r"(\d+) ([a-z ]+?)(?:, | of 3000 \|$)", e5.split("outcomes: ")[1]))
    assert sum(counts.values()) == 3000, e5
    assert ("no droplet lands" in e5) == ("landed" not in counts)
    # the design search's top designs: as many as the table lists (pruned strings are not)
    lines = md.splitlines()
    (at,) = [i for i, line in enumerate(lines) if line.startswith("The top ")]
    table = [line for line in lines[at - 13:at] if line.startswith("| ")]
    assert lines[at].startswith(f"The top {len(table) - 1} designs found") and len(table) > 1
    # Part 2's best four say which came from the refinement
    assert "| Pi | from |" in md and "| the refinement |" in md
    # the bed's design gives its net charge, not the magnitudes' sum under that name
    assert "the net charge is" in md and "the total charge is" not in md
    # CMA-ES's and the GA's budget there is counted from the gradient's evaluations (a
    # one-sided difference Jacobian's forward runs), not timed, so no machine changes it
    budget, each = map(int, re.search(
        r"budget of (\d+) forward evaluations, .*? \((\d+) each\)", md).groups())
    (row,) = [line for line in md.splitlines() if line.startswith("| gradient: least squares")]
    assert budget == max(40, int(row.split("|")[3]) * each) and each == 101
    # and the table's counts are that budget's, to a generation (CMA-ES runs generations of
    # 17 for 100 charges up to the budget's whole twenties; the GA 16 new strings a
    # generation after its first 20)
    count = {line.split("|")[1].strip(): int(line.split("|")[3]) for line in md.splitlines()
             if line.startswith(("| CMA-ES |", "| the GA ("))}
    assert count["CMA-ES"] == 17 * math.ceil(20 * (budget // 20) / 17), count
    assert count["the GA (20 strings)"] == 4 + 16 * max(2, budget // 16), count
    assert len(list((quick_report / "figures").glob("*landing-temperature.png"))) == 2
    # every caption says what the colours mean
    for line in md.splitlines():
        if line.startswith("*") and line.endswith("*") and "Figure" in line:
            assert any(w in line for w in ("Colour", "colour", "red", "blue")), line
    assert "../shared" not in md and "ERRATA.md" not in md
    # every table is also a CSV file, in order, with the cells the report prints
    tables = sorted((quick_report / "tables").iterdir())
    assert len(tables) == sum(line.startswith("|---|") for line in md.splitlines()) >= 10
    assert tables[-1].name == f"{len(tables):02d}-run-time-quick-run.csv"
    timed = tables[-1].read_text().splitlines()
    assert timed[0] == "section,wall time [s]" and timed[-1].startswith("total,")
    assert f"| {timed[-1].replace(',', ' | ')} |" in md
    # the command line's manifest lists them, so --force removes them with the report
    listed = json.loads((quick_report / "manifest.json").read_text())["files"]
    assert {f"tables/{t.name}" for t in tables} <= set(listed)
    for heading in ("The worked example", "The design search", "Part 1", "Part 2", "Errata",
                    "Fault tolerance", "Many-body printing", "A ring printed 2 times",
                    "A large bed", "Designing the bed", "Run time"):
        assert heading in md
    figures = sorted((quick_report / "figures").iterdir())
    assert len(figures) >= 11
    numbers = [int(f.name.split("-")[0]) for f in figures]
    assert numbers == list(range(1, len(figures) + 1))  # numbered in order, none skipped
    for line in md.splitlines():
        if line.startswith("!["):
            assert (quick_report / line.split("](")[1].rstrip(")")).is_file()
    html = (quick_report / "report.html").read_text()
    assert html.count("<img ") == md.count("![") and "data:image/png;base64," in html
    assert 'src="figures/' not in html  # self-contained
    errata = (Path(rp.__file__).resolve().parents[2] / "docs" / "errata.md").as_uri()
    assert f'<a href="{errata}">docs/errata.md</a>' in html  # run from this clone


@pytest.mark.skipif(not (BROWSER and DRIVER), reason="needs chromium and chromedriver")
def test_every_figure_loads_in_a_headless_browser(quick_report):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = BROWSER
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    try:
        driver.get((quick_report / "report.html").resolve().as_uri())
        images = driver.execute_script(
            "return Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.alt])")
        assert len(images) >= 11
        broken = [alt for complete, width, alt in images if not (complete and width > 0)]
        assert not broken, broken
        assert "robotprint" in driver.title
    finally:
        driver.quit()


def test_tolerance_study_is_seeded_and_the_bed_forgives(small):
    sc = small.with_overrides({"numerics.duration": 0.1})
    a = tolerance_study(sc, samples=6, seed=3)
    b = tolerance_study(sc, samples=6, seed=3)
    np.testing.assert_array_equal(a.pi["with"], b.pi["with"])
    assert np.all(a.deviation["with"] > 0) and np.all(a.deviation["without"] > 0)
    zero = tolerance_study(sc, samples=3, angle_noise=0, rate_noise=0, extrusion_noise=0)
    assert np.all(zero.pi["with"] == 0) and np.all(zero.deviation["without"] == 0)
    with pytest.raises(rp.InputError, match="--rate-noise"):
        tolerance_study(sc, samples=3, rate_noise=-1)
    # a print whose droplets all land at the origin has no Pi to measure against (it gave
    # NaN): released above it with no sideways speed, in still air, with no charge
    still = rp.load_scenario("example", {
        "arm.rates": [0.0, 0.0, 0.0], "arm.base": [-1.0, 2.6, -0.5],
        "air.velocity": [0.0, 0.0, 0.0], "bed.pixel_charge": 0.0,
        "numerics.duration": 0.002, "material.charge_density": [0.0, 0.0]})
    assert np.all(rp.initial_states(still)[1][:, [0, 2, 3, 5]] == 0.0)
    with pytest.raises(rp.InputError, match="all end at the origin"):
        tolerance_study(still, samples=2, angle_noise=0, rate_noise=0, extrusion_noise=0)


def test_tolerance_cli(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "robotprint", "tolerance", "assignment",
                           "--set", "numerics.duration=0.05", "--set",
                           "numerics.settling_time=0.5", "--samples", "4", "--out",
                           str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    for name in ("tolerance.json", "tolerance.csv", "tolerance.png"):
        assert (tmp_path / name).is_file()
    bad = subprocess.run([sys.executable, "-m", "robotprint", "tolerance", "assignment",
                          "--samples", "1", "--out", str(tmp_path / "x")], capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "--samples" in bad.stderr and not (tmp_path / "x").exists()


def test_the_rayleigh_limit_is_the_hand_value():
    from robotprint.report import rayleigh_limit

    # 8 pi (8.854e-12 x 0.6 x (1e-3)^3)^(1/2) = 8 pi x 7.2886e-11 = 1.8318e-9 C, by hand
    assert rayleigh_limit(1e-3) == pytest.approx(1.8318e-9, rel=1e-4)
    # q_R goes as R^(3/2) and gamma^(1/2)
    assert rayleigh_limit(4e-3, 2.4) == pytest.approx(8 * 2 * 1.8318e-9, rel=1e-4)


def test_the_ring_spread_tells_a_circle_off_the_centre_from_a_blurred_one():
    from types import SimpleNamespace

    from robotprint.report import _ring_spread

    angle = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    circle = np.stack([0.01 + 0.1 * np.cos(angle), np.zeros_like(angle),
                       0.1 * np.sin(angle)], axis=1)  # radius 0.1 m, 10 mm off the centre
    result = SimpleNamespace(landing_position=circle, landed=np.ones(angle.size, bool))
    mean, about_bed, about_own, off = _ring_spread(result)
    # about the bed's centre r = sqrt(0.1^2 + 0.02 x 0.1 cos a + 0.01^2): mean 0.1 + 1/4
    # x 0.01^2 / 0.1 to second order, RMS about it 0.01 / sqrt(2)
    assert mean == pytest.approx(0.10025, rel=1e-4)
    assert about_bed == pytest.approx(0.01 / np.sqrt(2), rel=2e-3)
    assert about_own < 1e-12 and off == pytest.approx(0.01, rel=1e-9)
    # the fitted circle, unlike the points' mean, stays put where droplets crowd on one side
    crowded = np.concatenate([circle, circle[:1000]])
    result = SimpleNamespace(landing_position=crowded, landed=np.ones(len(crowded), bool))
    assert _ring_spread(result)[2] < 1e-12
    assert _ring_spread(result)[3] == pytest.approx(0.01, rel=1e-9)



def test_the_best_four_name_a_design_the_refinement_kept_as_the_gas():
    """A start the refinement cannot improve comes back as it is: the GA's own design,
    which the Part 2 table must not call the refinement's."""
    from robotprint.design.refine import Refinement
    from robotprint.design.space import load_design
    from robotprint.report import _refined

    space = load_design("part2").space
    a, b = space.lower + 0.25 * space.width, space.lower + 0.5 * space.width
    better = Refinement(a, b, 0.2, 0.1, 10)
    kept = Refinement(a, a, 0.2, 0.2, 10)
    result = type("R", (), {"refinements": [better, kept]})
    assert _refined(result, space) == [space.as_dict(b)]


def test_the_reports_tables_are_written_as_csv_in_order(tmp_path):
    """Each table becomes ``tables/NN-<heading>.csv``, read back by the csv module to the
    cells given (a comma inside a cell quoted); a user's own file there is kept."""
    import csv

    from robotprint.report import Report

    (tmp_path / "tables").mkdir()
    (tmp_path / "tables" / "07-mine.csv").write_text("a\n")
    report = Report(tmp_path)
    report.heading("1. The worked example: Pi, 3 s")
    report.table(["design", "Pi"], [["a, b", "0.0562"], ["c", "-"]])
    report.table(["another"], [["1"]])
    report.heading("Π: λ")
    report.table(["section", "wall time [s]"], [["total", "1.0"]])
    report.write()
    names = sorted(p.name for p in (tmp_path / "tables").iterdir())
    assert names == ["01-1-the-worked-example-pi-3-s.csv", "02-1-the-worked-example-pi-3-s.csv",
                     "03-table.csv", "07-mine.csv"]
    with open(tmp_path / "tables" / names[0], newline="") as stream:
        assert list(csv.reader(stream)) == [["design", "Pi"], ["a, b", "0.0562"], ["c", "-"]]
