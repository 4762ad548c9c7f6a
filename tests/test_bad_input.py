"""About 130 broken inputs fed to the command line: each must end with exit status 2 and
one line ``robotprint: error: <field>: ...`` naming the field, without a traceback, and
leave the working folder exactly as it was (no output folder, no scenario.toml, no
checkpoint).

The command line runs in this process (``robotprint.cli.main`` with ``sys.argv`` set), so
the whole battery takes seconds; tests/test_cli.py runs the real console script.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io

import robotprint as rp
from robotprint import cli

SMALL = ["--set", "numerics.duration=0.03", "--set", "numerics.settling_time=0.5"]
SIM = ["simulate", "assignment", "--out", "o", *SMALL]
STACK = ["simulate", "example", "--out", "o", "--set", "numerics.duration=0.01", "--set",
         "contact.capture=rest", "--set", "physics.deposition=stack"]
OPT = ["optimize", "part2", "--target", "target.npz", "--out", "o"]


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*"))}


def run_cli(args: list[str], monkeypatch, capsys) -> tuple[int, str, str]:
    monkeypatch.setattr(sys, "argv", ["robotprint", *args])
    with pytest.raises(SystemExit) as done:
        cli.main()
    captured = capsys.readouterr()
    return done.value.code, captured.out, captured.err


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A working folder with a valid target (the Part 2 design's free fall) and the
    broken files some cases name."""
    from robotprint.io import course_target, save_target
    from robotprint.scenario import read_toml

    monkeypatch.chdir(tmp_path)
    points = course_target()
    save_target(points, tmp_path / "target.npz", meta={"model": "freefall"})
    (tmp_path / "latin1.toml").write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    (tmp_path / "binary.toml").write_bytes(b"\x00\x01\x02robot\xff\xfe")
    (tmp_path / "broken.toml").write_text("[arm]\nrates = [1, 2\n")
    (tmp_path / "folder.toml").mkdir()
    (tmp_path / "unknown.toml").write_text("[arm]\ncolour = 'red'\n")
    (tmp_path / "a5.toml").write_text("arm = 5\n")
    (tmp_path / "dz.toml").write_text('[parameters]\n"arm.ratez[0]" = [1.0, 2.0]\n')
    (tmp_path / "utf16.toml").write_bytes("name = 'x'\n".encode("utf-16"))
    (tmp_path / "utf32.toml").write_bytes("name = 'x'\n".encode("utf-32"))
    # each kind of file given where the other belongs
    (tmp_path / "a-design.toml").write_text(read_toml("part2", kind="design")[1])
    (tmp_path / "a-scenario.toml").write_text("name = 'mine'\n[arm]\nrates = [1.0, 2.0, 3.0]\n")
    (tmp_path / "both.toml").write_text(
        "[bed]\npattern = 'cross'\npixel_mask = " + json.dumps([[True] * 10] * 10) + "\n")
    save_target(points * 1e300, tmp_path / "far.npz")
    (tmp_path / "a-file").write_text("keep me\n")
    (tmp_path / "empty.csv").write_text("")
    (tmp_path / "header-only.csv").write_text("x,y,z\n")
    (tmp_path / "nan.csv").write_text("x,y,z\n" + "\n".join(["nan,0,1"] * 3000) + "\n")
    (tmp_path / "garbage.csv").write_text("x,y,z\n1,2,3\nfour,five,six\n")
    (tmp_path / "short.csv").write_text("x,y,z\n1,0,2\n")
    # a first row with numbers in it is a broken row, not a header to skip
    (tmp_path / "bad-first.csv").write_text(
        "0.1,0.2,oops\n" + "\n".join(f"{x:.17g},0,{z:.17g}" for x, _, z in points) + "\n")
    # numbers apart by something else than commas: numpy's savetxt, a spreadsheet's export
    np.savetxt(tmp_path / "spaces.csv", points)
    (tmp_path / "semicolons.csv").write_text("x;y;z\n1;0;2\n")
    (tmp_path / "one-semicolon-row.csv").write_text("1;2;3;\n")
    (tmp_path / "tabs.csv").write_text("x\ty\tz\n1\t0\t2\n")
    (tmp_path / "tabs-and-spaces.csv").write_text("1\t0 2\n")
    # brackets deeper than Python's TOML parser recurses (RecursionError, not a decode error)
    (tmp_path / "deep.toml").write_text('name = "x"\n[droplet]\nradius = ' + "[" * 2000 + "\n")
    (tmp_path / "deep-string.toml").write_text(
        'name = "x"\n[droplet]\nradius = "' + "[" * 2000 + '"\n')
    (tmp_path / "nan-header.csv").write_text(  # a header whose third name float() reads
        "x,y,nan\n" + "\n".join(f"{x:.17g},0,{z:.17g}" for x, _, z in points[:5]) + "\n")
    (tmp_path / "not-a-zip.npz").write_bytes(b"\x80\x04 not a zip archive" + bytes(64))
    np.savez(tmp_path / "objects.npz", ri=np.array([{"x": 1}] * 3, dtype=object))
    save_target(points * 1e-300, tmp_path / "tiny.npz")
    scipy.io.savemat(tmp_path / "logical.mat", {"ri": (points != 0).T})  # MATLAB's logical
    (tmp_path / "junk.mat").write_bytes(b"MATLAB 5.0 but not really" + bytes(range(256)))
    (tmp_path / "target.txt").write_text("1 2 3\n")
    (tmp_path / "targetdir.mat").mkdir()
    (tmp_path / "taken" / "best.json").mkdir(parents=True)  # an earlier run's folder, with
    (tmp_path / "taken" / "result.npz").mkdir()              # folders where files go
    (tmp_path / "taken" / "manifest.json").write_text(
        json.dumps({"status": "complete", "files": [], "identity": None}))

    scipy.io.savemat(tmp_path / "complex.mat", {"ri": points.T * (1 + 1j)})
    scipy.io.savemat(tmp_path / "text.mat", {"ri": "not numbers"})
    (tmp_path / "design-latin1.toml").write_bytes(
        "[parameters]\n'arm.rates[0]' = [15.0, 16.0]\nname = 'd\xe9'\n".encode("latin-1"))
    return tmp_path


def design(tmp_path: Path, body: str, name: str = "d.toml") -> str:
    path = tmp_path / name
    path.write_text(body)
    return str(path)


BASE = '[parameters]\n"arm.rates[0]" = [15.0, 16.0]\n'

CASES = [
    # ---- simulate: inf / nan in any float, absurd sizes, types --------------------------
    (SIM + ["--set", "numerics.duration=inf"], "numerics.duration"),
    (SIM + ["--set", "numerics.duration=nan"], "numerics.duration"),
    (SIM + ["--set", "numerics.dt=inf"], "numerics.dt"),
    (SIM + ["--set", "droplet.radius=1e300"], "droplet.radius"),
    (SIM + ["--set", "droplet.radius=1e-300"], "droplet.radius"),
    (SIM + ["--set", "droplet.radius=nan"], "droplet.radius"),
    (SIM + ["--set", "numerics.dt=1e-9"], "numerics.max_droplets"),
    (["simulate", "assignment", "--out", "o", "--set", "numerics.dt=1e-12"],
     "numerics.max_droplets"),
    (["simulate", "assignment", "--out", "o", "--set", "numerics.duration=1e300",
      "--set", "numerics.dt=1e-300"], "numerics.dt: dt = 1e-300 s over numerics.duration = "
     "1e+300 s releases too many droplets, more than numerics.max_droplets = 10000000; raise "
     "numerics.max_droplets or release fewer"),
    (SIM + ["--set", "bed.pixels=true"], "bed.pixels"),
    (SIM + ["--set", "bed.pixels=5.5"], "bed.pixels"),
    (SIM + ["--set", "bed.pixels=0"], "bed.pixels"),
    (SIM + ["--set", "bed.pixels=100000"], "bed.pixels"),
    (SIM + ["--set", 'droplet.radius="0.002"'], "droplet.radius"),
    (SIM + ["--set", "droplet.radius=true"], "droplet.radius"),
    (SIM + ["--set", "arm={rates=[1,2,3]}"], "must name a field"),
    (SIM + ["--set", "bed={pixels=3}"], "must name a field"),
    (SIM + ["--set", "air.velocity[0]=inf"], "air.velocity[0]"),
    (SIM + ["--set", "air.velocity=[1, 2]"], "air.velocity"),
    (SIM + ["--set", "air.velocity=[1, 2, 3, 4]"], "air.velocity"),
    (SIM + ["--set", "air.density=-inf"], "air.density"),
    (SIM + ["--set", "air.viscosity=0"], "air.viscosity"),
    (SIM + ["--set", "air.conductivity=1e-320"], "air.conductivity"),
    (SIM + ["--set", "fields.gravity[1]=nan"], "fields.gravity[1]"),
    (SIM + ["--set", "fields.magnetic_field[2]=inf"], "fields.magnetic_field[2]"),
    (SIM + ["--set", "fields.magnetic_gradient[1][1]=nan"], "fields.magnetic_gradient[1][1]"),
    (SIM + ["--set", "bed.pixel_charge=nan"], "bed.pixel_charge"),
    (SIM + ["--set", "bed.pixel_charge=inf"], "bed.pixel_charge"),
    (SIM + ["--set", "bed.pixel_charge=[[1.0, 2.0]]"], "bed.pixel_charge"),
    (SIM + ["--set", "bed.temperature=inf"], "bed.temperature"),
    (SIM + ["--set", "bed.temperature=1e6"], "bed.temperature"),
    (SIM + ["--set", "bed.size=0"], "bed.size"),
    (SIM + ["--set", "bed.softening_length=-1"], "bed.softening_length"),
    (SIM + ["--set", "air.temperature=-5"], "air.temperature"),
    (SIM + ["--set", "droplet.initial_temperature=1e10"], "droplet.initial_temperature"),
    (SIM + ["--set", "droplet.initial_temperature=nan"], "droplet.initial_temperature"),
    (SIM + ["--set", "numerics.tolerance=nan"], "numerics.tolerance"),
    (SIM + ["--set", "droplet.magnetic_coefficient=inf"], "droplet.magnetic_coefficient"),
    (SIM + ["--set", "extrusion.velocity[1]=nan"], "extrusion.velocity[1]"),
    (SIM + ["--set", "extrusion.velocity[0]=-inf"], "extrusion.velocity[0]"),
    (SIM + ["--set", "arm.rates[2]=1e400"], "arm.rates[2]"),
    (SIM + ["--set", "arm.link_lengths[0]=-1"], "arm.link_lengths[0]"),
    (SIM + ["--set", "arm.initial_angles[0]=nan"], "arm.initial_angles[0]"),
    (SIM + ["--set", "material.density=[1, -1]"], "material.density[1]"),
    (SIM + ["--set", "material.density[0]=1e308"], "material.density"),
    (SIM + ["--set", "material.heat_capacity[0]=inf"], "material.heat_capacity[0]"),
    (SIM + ["--set", "material.charge_density[1]=nan"], "material.charge_density[1]"),
    (SIM + ["--set", "material.volume_fraction=nan"], "material.volume_fraction"),
    (SIM + ["--set", "material.emissivity=2"], "material.emissivity"),
    (SIM + ["--set", "material.conductivity_bound=middle"], "material.conductivity_bound"),
    (SIM + ["--set", "thermal.contact_depth=-1"], "thermal.contact_depth"),
    (SIM + ["--set", "thermal.drag_heating_efficiency=inf"], "thermal.drag_heating_efficiency"),
    (SIM + ["--set", "thermal.convection_coefficient=nan"], "thermal.convection_coefficient"),
    (SIM + ["--set", "numerics.release_interval=0"], "numerics.release_interval"),
    (SIM + ["--set", "numerics.release_interval=1.5"], "numerics.release_interval"),
    (SIM + ["--set", "numerics.max_steps=1e20"], "numerics.max_steps"),
    (SIM + ["--set", "numerics.max_steps=true"], "numerics.max_steps"),
    (SIM + ["--set", "numerics.settling_time=0"], "numerics.settling_time"),
    (SIM + ["--set", "numerics.settling_time=inf"], "numerics.settling_time"),
    (SIM + ["--set", "numerics.settling_time=1e308"], "numerics.settling_time: "
     "numerics.duration = 0.03 s and a settling time of 1e+308 s make too many steps of "
     "dt = 0.001 s, more than 2^53"),
    (["show", "example", "--set", "numerics.settling_time=1e16"],
     "numerics.settling_time: numerics.duration = 1 s and a settling time of 1e+16 s make "
     "1e+20 steps"),
    (["show", "assignment", "--set", "numerics.release_interval=10000000000", "--set",
      "numerics.dt=1e-16"], "numerics.dt: numerics.duration = 3 s and a settling time of "
     "0.6 s make 3.6e+16 steps of dt = 1e-16 s"),
    (["show", "example", "--set", f"numerics.release_interval={10**400}"],
     "numerics.release_interval: about 1e400 steps of numerics.dt = 0.0001 s outlast "
     "numerics.duration = 1 s, so no droplet is released; give at most 10000"),
    (SIM + ["--set", "numerics.release_interval=31"], "numerics.release_interval: 31 steps of "
     "numerics.dt = 0.001 s outlast numerics.duration = 0.03 s, so no droplet is released; "
     "give at most 30, or"),
    (SIM + ["--set", "numerics.duration=1e-4"], "numerics.duration: 0.0001 s is shorter than "
     "one step of numerics.dt = 0.001 s, so no droplet is released"),
    # a contact too stiff to follow in sub-steps, or whose step is not a number
    (STACK + ["--set", "contact.stiffness=1e308"],
     "contact.stiffness: 1e+308 needs 3.83e+153 sub-steps of each dt = 0.0001 s"),
    (STACK + ["--set", "contact.law=hertz", "--set", "contact.youngs_modulus=1e308"],
     "contact.youngs_modulus: 1e+308 needs 7.84e+121 sub-steps"),
    (STACK + ["--set", "contact.law=hertz", "--set", "contact.youngs_modulus=5e-324"],
     "contact.youngs_modulus: 4.94066e-324 makes a contact whose time step is not a number"),
    (SIM + ["--set", "numerics.domain_radius=1e200"], "numerics.domain_radius"),
    (SIM + ["--set", "numerics.scheme=euler"], "numerics.scheme"),
    (SIM + ["--set", "numerics.field_precision=half"], "numerics.field_precision"),
    (SIM + ["--set", "numerics.max_memory=0"], "numerics.max_memory"),
    (SIM + ["--set", "numerics.max_memory=1e-9"], "numerics.max_memory"),
    (SIM + ["--set", "numerics.max_droplets=0"], "numerics.max_droplets"),
    (SIM + ["--set", "physics.drag=newton"], "physics.drag"),
    (SIM + ["--set", "physics.electric=1"], "physics.electric"),
    (SIM + ["--set", "bed.pattern=star"], "bed.pattern"),
    (SIM + ["--set", "bed.pixel_mask=[[1]]"], "bed.pixel_mask"),
    (SIM + ["--set", "bed.pixel_mask=[[true]]"], "bed.pixel_mask"),
    (SIM + ["--set", "arm.rates[7]=1"], "arm.rates[7]: index 7 is out of range (arm.rates "
     "has 3 entries)"),
    (SIM + ["--set", "arm.rates[0][0]=1"], "arm.rates[0][0]: arm.rates[0] is a single value, "
     "not a list to index"),
    (SIM + ["--set", "arm[0]=1"], "arm[0]: arm is a table, not a list to index"),
    (SIM + ["--set", "numerics.dt=1979-05-27"], "must be a number (got the date 1979-05-27)"),
    (SIM + ["--set", "numerics.dt=07:32:00"], "(got the time 07:32:00)"),
    (SIM + ["--scheme", "seed", "--set", "numerics.scheme=rk4"], "--scheme: numerics.scheme "
     "is given by --set too; give one of them"),
    (SIM + ["--set", "arm.rates[x]=1"], "an index must be a whole number >= 0"),
    (SIM + ["--set", "arm.rates[-1]=1"], "an index must be a whole number >= 0"),
    (SIM + ["--set", "robot.rates=1"], "unknown section"),
    (SIM + ["--set", "arm.speed=1"], "arm.speed: unknown key"),
    (SIM + ["--set", "=5"], "--set"),
    (SIM + ["--set", "arm.rates[0]="], "--set"),
    (SIM + ["--set", "name=5"], "name"),
    (SIM + ["--scheme", "euler"], "numerics.scheme"),
    (SIM + ["--export", "pdf"], "--export"),
    (SIM + ["--animate", "avi"], "--animate"),
    (SIM + ["--frames", "1"], "--frames"),
    (SIM + ["--animate", "gif", "--set", "numerics.max_memory=0.001"],
     "numerics.max_memory"),
    (SIM + ["--bogus"], "--bogus"),
    (["simulate", "assignment", "--out", "a-file/below"], "--out"),
    (["simulate", "assignment", "--out", "a-file"], "--out"),
    (["simulate", "assignment", "--out", "taken"], "give --force to replace them"),
    (["simulate", "assignment", "--out", "taken", "--force"],
     "result.npz' is a folder, where this run"),
    (["optimize", "part2", "--target", "target.npz", "--out", "taken", "--force"],
     "best.json' is a folder, where this run"),
    (["simulate", "latin1.toml", "--out", "o"], "not UTF-8"),
    (["simulate", "binary.toml", "--out", "o"], "binary"),
    (["simulate", "broken.toml", "--out", "o"], "not valid TOML"),
    (["simulate", "folder.toml", "--out", "o"], "is a folder"),
    (["simulate", "missing.toml", "--out", "o"], "cannot read"),
    (["simulate", "no-such-preset", "--out", "o"], "neither a file nor a preset"),
    (["simulate", "unknown.toml", "--out", "o"], "arm.colour: unknown key"),
    (["simulate", "a-design.toml", "--out", "o"], "scenario: 'a-design.toml' is a design file "
     "(it has [parameters]), not a scenario: give it to robotprint optimize"),
    (["show", "a-design.toml"], "'a-design.toml' is a design file"),
    (["optimize", "a-scenario.toml", "--target", "target.npz", "--out", "o"],
     "design: 'a-scenario.toml' is a scenario file, not a design: a design names its "
     "[parameters]"),
    (["simulate", "both.toml", "--out", "o"], "bed.pattern"),
    (["simulate", "--out", "o"], "SCENARIO"),
    (["simulate", "assignment"], "--out"),
    (["show", "assignment", "--set", "numerics.duration=inf"], "numerics.duration"),
    (["show", "part2", "--set", "numerics.duration=1"], "a design preset is shown as its file"),
    (["show", "nosuch"], "'nosuch' is neither a file nor a preset (scenario presets: "),
    (["show", "deep.toml"], "'deep.toml' nests its arrays or tables too deeply for the TOML"),
    (["show", "deep-string.toml"], "droplet.radius: must be a number, not a string; as TOML it "
     "does not parse (check its brackets, commas and quotes) (got '[[["),
    (["show", "assignment", "--set", "droplet.radius=" + "[" * 2000],
     "droplet.radius: must be a number, not a string; as TOML it does not parse"),
    (SIM + ["--set", "arm.rates=[1, 2, 3"], "arm.rates: must be a list, not a string; as TOML "
     "it does not parse (check its brackets, commas and quotes) (got '[1, 2, 3')"),
    (SIM + ["--set", "bed.pixel_charge=[[1e-6, 2e-6]"], "bed.pixel_charge: must be a number, "
     "not a string; as TOML it does not parse"),
    (["show", "a5.toml"], "arm: must be a table of keys (a [section] in TOML) (got 5)"),
    (["show", "utf16.toml"], "scenario: 'utf16.toml' is UTF-16 text; TOML is UTF-8 (save it as "
     "UTF-8)"),
    (["show", "utf32.toml"], "scenario: 'utf32.toml' is UTF-32 text"),
    (OPT + ["--tol", "1", "--tol", "x"], "--tol: must be a number (got 'x')"),
    (["target", "assignment", "--out", ".mat"], "--out: '.mat' has no name before its suffix; "
     "give one such as 'target.mat'"),
    (OPT + ["--mating-range", "0.5", "--generations", "2"], "--mating-range: must be a number "
     "(got '--generations')"),
    (OPT + ["--population", "1.5"], "--population: must be a whole number (got '1.5')"),
    (["optimize", "dz.toml", "--target", "target.npz", "--out", "o"], "design: "
     "parameters.arm.ratez[0]: unknown key 'ratez'; did you mean rates?"),
    (["show", "nosuch"], "; design presets: assignment-full, "),
    # ---- optimize -------------------------------------------------------------------------
    (OPT + ["--seed", "-1"], "--seed"),
    (OPT + ["--seed", str(2**40)], "--seed"),
    (OPT + ["--seed", "abc"], "--seed"),
    (OPT + ["--population", "1e9"], "--population"),
    (OPT + ["--population", "1000000000"], "ga.population"),
    (OPT + ["--population", "1"], "ga.population"),
    (OPT + ["--parents", "4"], "--children"),
    (OPT + ["--children", "3"], "ga.children"),
    # the GA's breeding flags where no GA runs, which ignored them
    (OPT + ["--optimizer", "cma", "--children", "2"], "--children: sets how the GA breeds, "
     "and --optimizer cma runs no GA; drop it, or use --optimizer ga"),
    (OPT + ["--optimizer", "de", "--mating-range", "0", "1"], "--mating-range: sets how"),
    (OPT + ["--optimizer", "hybrid", "--parents", "4"], "--optimizer hybrid with "
     "hybrid.first = 'cma' runs no GA"),
    (OPT + ["--mating-range", "-inf", "inf"], "ga.mating_range"),
    (OPT + ["--mating-range", "1", "0"], "ga.mating_range"),
    (OPT + ["--mating-range", "0", "5"], "ga.mating_range"),
    (OPT + ["--mating-range", "nan", "1"], "ga.mating_range"),
    (OPT + ["--tol", "nan"], "ga.tolerance"),
    (OPT + ["--tol", "-1"], "ga.tolerance"),
    (OPT + ["--generations", "0"], "ga.generations"),
    (OPT + ["--optimizer", "sgd"], "--optimizer"),
    (OPT + ["--executor", "gpu"], "--executor"),
    (OPT + ["--executor", "serial", "--dask-scheduler", "tcp://127.0.0.1:1"],
     "--dask-scheduler"),
    (OPT + ["--workers", "0"], "--workers"),
    (OPT + ["--resume", "--optimizer", "cma"], "--resume"),
    (OPT + ["--resume"], "--resume"),
    (OPT + ["--set", "arm.rates[0]=nan"], "arm.rates[0]"),
    (["optimize", "part2", "--target", "targetdir.mat", "--out", "o"], "is a folder"),
    (["optimize", "part2", "--target", "missing.mat", "--out", "o"], "no such file"),
    (["optimize", "part2", "--target", "/dev/zero", "--out", "o"], "not a regular file"),
    (["optimize", "part2", "--target", "empty.csv", "--out", "o"], "holds no points"),
    (["optimize", "part2", "--target", "header-only.csv", "--out", "o"], "holds no points"),
    (["optimize", "part2", "--target", "complex.mat", "--out", "o"], "complex"),
    (["optimize", "part2", "--target", "text.mat", "--out", "o"], "target"),
    (["optimize", "part2", "--target", "nan.csv", "--out", "o"], "non-finite"),
    (["optimize", "part2", "--target", "garbage.csv", "--out", "o"], "line 3"),
    (["optimize", "part2", "--target", "short.csv", "--out", "o"], "has 1 droplet, the design"),
    (["optimize", "part2", "--target", "target.txt", "--out", "o"], ".mat, .npz or .csv"),
    (["optimize", "part2", "--target", "bad-first.csv", "--out", "o"],
     "line 1: expected three numbers x, y, z, got '0.1,0.2,oops'"),
    (["optimize", "part2", "--target", "spaces.csv", "--out", "o"],
     "'spaces.csv' line 1: the values are separated by spaces; a CSV target separates x, "
     "y, z by commas"),
    (["optimize", "part2", "--target", "semicolons.csv", "--out", "o"],
     "line 2: the values are separated by semicolons"),
    (["optimize", "part2", "--target", "one-semicolon-row.csv", "--out", "o"],
     "line 1: the values are separated by semicolons"),
    (["optimize", "part2", "--target", "tabs.csv", "--out", "o"],
     "line 2: the values are separated by tabs"),
    (["optimize", "part2", "--target", "tabs-and-spaces.csv", "--out", "o"],
     "line 1: the values are separated by spaces and tabs; a CSV target separates x, y, z"),
    (["optimize", "part2", "--target", "nan-header.csv", "--out", "o"],
     "has 5 droplets, the design releases 3000"),
    (["optimize", "part2", "--target", "not-a-zip.npz", "--out", "o"],
     "is not an .npz file (not a zip archive of NumPy arrays)"),
    (["optimize", "part2", "--target", "objects.npz", "--out", "o"],
     "holds Python objects, not arrays of numbers"),
    (["optimize", "part2", "--target", "tiny.npz", "--out", "o"],
     "the points lie too close to the origin"),
    (["optimize", "part2", "--target", "logical.mat", "--out", "o"],
     "holds 'ri' as logical values, not numbers"),
    (["target", "example", "--model", "freefall", "--set", "arm.base=[0,0.5,0]", "--out",
      "t.npz"], "released below the bed (y < 0)"),
    (["optimize", "part2", "--target", "junk.mat", "--out", "o"], "cannot read"),
    (["optimize", "part2", "--target", "target.npz", "--out", "a-file/x"], "--out"),
    (["optimize", "design-latin1.toml", "--target", "target.npz", "--out", "o"], "not UTF-8"),
    (["optimize", "binary.toml", "--target", "target.npz", "--out", "o"], "binary"),
    # ---- target ---------------------------------------------------------------------------
    (["target", "assignment", "--out", "targetdir.mat"], "is a folder"),
    (["target", "assignment", "--out", "t.txt"], ".mat, .npz or .csv"),
    (["target", "course", "--out", "target.npz"], "--out: 'target.npz' exists; give "
                                                  "another file name, or --force"),
    (["target", "assignment", "--out", "a-file/t.mat"], "which is a file"),
    (["target", "course", "--out", "t.mat", "--set", "arm.rates[0]=1"], "--set"),
    (["target", "course", "--out", "t.mat", "--model", "full"], "--model"),
    (["target", "assignment", "--out", "t.mat", "--model", "magic"], "--model"),
    (["target", "assignment", "--out", "t.mat", "--model", "freefall",
      "--set", "fields.gravity=[0, 9.81, 0]"], "fields.gravity"),
    (["target", "assignment", "--out", "t.mat", "--set", "numerics.dt=1e-10"],
     "numerics.max_droplets"),
    # ---- tolerance, reproduce ---------------------------------------------------------------
    (["tolerance", "assignment", "--out", "o", "--samples", "1"], "--samples"),
    (["tolerance", "assignment", "--out", "o", "--samples", "1000000000"], "--samples"),
    (["tolerance", "assignment", "--out", "o", "--angle-noise", "nan"], "--angle-noise"),
    (["tolerance", "assignment", "--out", "o", "--rate-noise", "-1"], "--rate-noise"),
    (["tolerance", "assignment", "--out", "o", "--extrusion-noise", "inf"],
     "--extrusion-noise"),
    (["tolerance", "assignment", "--out", "o", "--seed", "-1"], "--seed"),
    (["tolerance", "assignment", "--out", "o", "--samples", "50000"], "numerics.max_memory"),
    (["reproduce", "--out", "o", "--seed", "-1"], "--seed"),
    (["reproduce", "--out", "o", "--target", "missing.mat"], "no such file"),
    (["reproduce", "--out", "a-file"], "--out"),
    (SIM + ["--frames", "50"], "--frames: sets the frames of --animate and of --export vtk"),
    (["optimize", "part2", "--target", "far.npz", "--out", "o"],
     "target: the points lie too far out (up to 1.97e+300 m): their distances from the "
     "origin, Pi's denominator, overflow"),
    (["reproduce", "--out", "o", "--target", "far.npz", "--quick"], "too far out"),
]


@pytest.mark.parametrize("args, words", CASES, ids=[f"{i}-{a[0]}-{w}" for i, (a, w) in
                                                   enumerate(CASES)])
def test_broken_input_exits_2_with_one_line_and_writes_nothing(workdir, monkeypatch, capsys,
                                                                args, words):
    before = _snapshot(workdir)
    code, out, err = run_cli(args, monkeypatch, capsys)
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert len(lines) == 1, err
    assert lines[0].startswith("robotprint: error: ") and words in lines[0], lines[0]
    assert "Traceback" not in err and out == ""
    assert _snapshot(workdir) == before


def test_too_few_parents_is_not_told_to_give_children(workdir, monkeypatch, capsys):
    """--parents 1 is refused for itself (P >= 2), without the hint for a design's
    ga.children that P cannot hold, which asked for "an even number at most 1"."""
    code, _, err = run_cli(OPT + ["--population", "2", "--parents", "1"], monkeypatch, capsys)
    assert code == 2 and "ga.parents: must be at least 2 (got 1)" in err
    assert "--children" not in err, err
    # nor is a population that P and the design's 10 children outgrow (S = 100)
    code, _, err = run_cli(OPT + ["--parents", "96"], monkeypatch, capsys)
    assert code == 2 and "ga.population: must be at least ga.parents + ga.children" in err
    assert "--children" not in err, err


DESIGN_CASES = [
    (BASE.replace("15.0, 16.0", "16.0, 15.0"), "low < high"),
    (BASE.replace("15.0, 16.0", "15.0, nan"), "parameters.arm.rates[0][1]"),
    (BASE.replace("15.0, 16.0", "-inf, inf"), "parameters.arm.rates[0][0]"),
    (BASE.replace("15.0, 16.0", "15, '16'"), "parameters.arm.rates[0][1]"),
    (BASE.replace("15.0, 16.0", "-1e308, 1e308"), "parameters.arm.rates[0]: bounds must be "
     "finite with low < high and a finite width"),
    ('[objective]\nmodel = "full"\n[parameters]\n"bed.pixel_charge" = {bounds = [-1e308, '
     '1e308]}\n', "parameters.bed.pixel_charge.bounds: must be finite with low < high and a "
     "finite width"),
    ('[objective]\nmodel = "full"\n[parameters]\n"bed.pixels" = [5.0, 10.0]\n',
     "parameters.bed.pixels: an integer field"),
    ('[objective]\nmodel = "full"\n[parameters]\n"bed.pixels" = [5, 10]\n',
     "parameters.bed.pixels: an integer field"),
    ('[objective]\nmodel = "full"\n[parameters]\n"physics.drag" = [1.0, 2.0]\n',
     "parameters.physics.drag"),
    ('[objective]\nmodel = "full"\n[parameters]\n"arm.rates" = [1.0, 2.0]\n',
     "parameters.arm.rates"),
    (BASE + "[ga]\nmating_range = [-inf, inf]\n", "ga.mating_range"),
    (BASE + "[ga]\npopulation = 1e9\n", "ga.population"),
    (BASE + "[ga]\npopulation = 1000000000\n", "ga.population"),
    (BASE + "[ga]\nprune = 1\n", "ga.prune"),
    (BASE + "[ga]\ngenerations = true\n", "ga.generations"),
    (BASE + "[ga]\ntolerance = nan\n", "ga.tolerance"),
    (BASE + "[refine]\nenabled = 'yes'\n", "refine.enabled"),
    (BASE + "[refine]\nsigma = inf\n", "refine.sigma"),
    (BASE + "[refine]\nmethod = 'cma'\nsigma = 1e-315\n",
     "refine.sigma: must be at least 1e-10 (got 1e-315)"),
    (BASE + "[refine]\nmax_evaluations = 1e12\n", "refine.max_evaluations"),
    (BASE + "[objective]\nmodel = 'exact'\n", "objective.model"),
    ("colour = 'red'\n" + BASE, "colour: unknown key"),
    # inside a table parameter: the key it does not know, and the key a limit is wrong in
    ('[objective]\nmodel = "full"\n[parameters]\n"bed.pixel_charge" = {bound = [-3e-4, 0.0]}\n',
     "parameters.bed.pixel_charge.bound: unknown key; did you mean bounds? (keys: bounds, "
     "start, total)"),
    ('[objective]\nmodel = "full"\n[parameters]\n"bed.pixel_charge" = {bounds = [-3e-4, 0.0], '
     'total = -1}\n', "parameters.bed.pixel_charge.total: must be greater than 0 (got -1)"),
    ('[objective]\nmodel = "full"\n[parameters]\nnumerics.dt = [1e-4, 1e-3]\n',
     "parameters.numerics: a table of dt; write a parameter's name in quotes, "
     '"numerics.dt" = ... (TOML reads an unquoted dotted name as a table)'),
    (BASE + "set = ['numerics.duration = inf']\n", "numerics.duration"),
    ('[objective]\nmodel = "full"\n[parameters]\n"arm.rates[2]" = [8.0, 12.0]\n'
     '[ga]\npopulation = 100000\nparents = 10\n', "numerics.max_memory"),
]


@pytest.mark.parametrize("body, words", DESIGN_CASES)
def test_broken_design_files(workdir, monkeypatch, capsys, body, words):
    path = design(workdir, body)
    before = _snapshot(workdir)
    code, out, err = run_cli(["optimize", path, "--target", "target.npz", "--out", "o"],
                             monkeypatch, capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and words in lines[0], err
    assert _snapshot(workdir) == before


HYBRID_ONE_SCALAR = ('[objective]\nmodel = "full"\n[parameters]\n"arm.rates[0]" = [15.0, 16.0]\n'
                     '"bed.pixel_charge" = {bounds = [-3e-4, 0.0], start = -8e-5}\n')


@pytest.mark.parametrize("body, optimizer, words", [
    (BASE, "cma", "--optimizer: 'cma' needs at least two design parameters (pycma does not "
     "support a search in 1-D); this design has one: use ga or de"),
    (BASE + "[refine]\nmethod = 'cma'\n", "ga", "refine.method: 'cma' needs at least two "
     "design parameters"),
    (BASE + "[refine]\nmethod = 'cma'\n", "de", "use 'least_squares'"),
    (HYBRID_ONE_SCALAR, "hybrid", "hybrid.first: 'cma' needs at least two design parameters "
     "(pycma does not support a search in 1-D); this design has one scalar parameter: use "
     "'ga'"),
])
def test_cma_es_on_one_dimension_is_refused_before_anything_is_written(
        workdir, monkeypatch, capsys, body, optimizer, words):
    """pycma does not support a search in one dimension (its step-size bounds fail on
    some runs), so CMA-ES as the optimizer, the hybrid's first stage or the refinement of a
    one-parameter search is refused in one line, at the command line and in Python."""
    path = design(workdir, body)
    before = _snapshot(workdir)
    code, _, err = run_cli(["optimize", path, "--target", "target.npz", "--out", "o",
                            "--optimizer", optimizer], monkeypatch, capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and words in lines[0], err
    assert _snapshot(workdir) == before
    with pytest.raises(rp.InputError, match=re.escape(words.replace("--optimizer", "optimizer"))):
        rp.optimize(rp.load_design(path), workdir / "target.npz", optimizer=optimizer,
                    out=workdir / "api")
    assert not (workdir / "api").exists()


def test_cma_es_runs_on_two_dimensions(workdir):
    """The check refuses one dimension only: CMA-ES on two parameters runs, and so does
    the refinement by CMA-ES of a two-parameter GA run (a few evaluations each)."""
    two = design(workdir, BASE + '"arm.rates[1]" = [-0.3, -0.1]\n[ga]\npopulation = 8\n'
                 'parents = 2\ngenerations = 2\n[refine]\nmethod = "cma"\nstarts = 1\n'
                 'max_evaluations = 20\n', "two.toml")
    for optimizer in ("cma", "ga"):
        result = rp.optimize(rp.load_design(two), workdir / "target.npz", optimizer=optimizer)
        assert np.isfinite(result.cost)


def _altered(path: Path, key: str, row: int, column: int | None, value: float) -> dict:
    """The checkpoint's data with one number of its ``key`` list replaced."""
    data = json.loads(path.read_text())
    if column is None:
        data[key][row] = value
    else:
        data[key][row][column] = value
    return data


def _checkpoint_run(workdir, monkeypatch, capsys) -> Path:
    """A finished two-generation GA run in workdir/o (free fall, a second)."""
    code, _, err = run_cli([*OPT, "--generations", "2", "--tol", "0", "--no-refine"],
                           monkeypatch, capsys)
    assert code == 0, err
    return workdir / "o" / "checkpoint.json"


@pytest.mark.parametrize("damage, words", [
    (lambda p: p.write_text(p.read_text()[: len(p.read_text()) // 2]), "not a valid checkpoint"),
    (lambda p: p.write_bytes(b"\x00\xff" * 100), "binary"),
    (lambda p: p.write_text(p.read_text().replace('"costs": [', '"costs": [NaN, ', 1)),
     "not a valid checkpoint"),
    (lambda p: p.write_text(json.dumps({**json.loads(p.read_text()), "population": [[1.0]]})),
     "inconsistent"),
    (lambda p: p.write_text(json.dumps({**json.loads(p.read_text()), "generation": "two"})),
     "inconsistent"),
    (lambda p: p.write_text(json.dumps({**json.loads(p.read_text()), "rng_state": {}})),
     "inconsistent"),
    (lambda p: p.write_text(json.dumps({**json.loads(p.read_text()), "digest": "x"})),
     "another design"),
    (lambda p: p.write_text("[1, 2, 3]"), "not a valid checkpoint"),
    (lambda p: p.write_text(json.dumps(_altered(p, "population", 0, 0, 1e6))),
     "outside the design's bounds"),
    (lambda p: p.write_text(json.dumps(_altered(p, "costs", 0, None, -1.0))), "negative costs"),
    (lambda p: (p.unlink(), p.mkdir()), "is a folder"),
    (lambda p: p.unlink(), "does not exist"),
])
def test_a_damaged_checkpoint_is_refused_on_resume(workdir, monkeypatch, capsys, damage, words):
    checkpoint = _checkpoint_run(workdir, monkeypatch, capsys)
    damage(checkpoint)
    before = _snapshot(workdir)
    code, _, err = run_cli([*OPT, "--generations", "2", "--tol", "0", "--no-refine",
                            "--resume"], monkeypatch, capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and words in lines[0], err
    assert _snapshot(workdir) == before


def test_a_checkpoint_folder_is_refused_without_resume(workdir, monkeypatch, capsys):
    (workdir / "o" / "checkpoint.json").mkdir(parents=True)
    before = _snapshot(workdir)
    code, _, err = run_cli(OPT, monkeypatch, capsys)
    assert code == 2 and "--out" in err and len(err.strip().splitlines()) == 1
    assert _snapshot(workdir) == before


def test_mating_range_of_infinities_leaves_no_checkpoint(workdir, monkeypatch, capsys):
    code, _, err = run_cli([*OPT, "--mating-range", "-inf", "inf"], monkeypatch, capsys)
    assert code == 2 and not (workdir / "o").exists()


def test_every_float_field_refuses_inf_and_nan_and_strings():
    """Walk every float of the scenario (not a list of them written by hand)."""
    import robotprint as rp

    sc = rp.load_scenario("assignment")
    data = sc.to_dict()
    floats = []

    def walk(value, key):
        if isinstance(value, dict):
            for k, v in value.items():
                walk(v, f"{key}.{k}" if key else k)
        elif isinstance(value, list):
            for i, v in enumerate(value):
                walk(v, f"{key}[{i}]")
        elif isinstance(value, float):
            floats.append(key)

    walk(data, "")
    assert len(floats) > 40
    for key in floats:
        for bad in (math.inf, -math.inf, math.nan, "0.002", True):
            with pytest.raises(rp.InputError) as err:
                sc.with_overrides({key: bad})
            assert key in str(err.value) and "\n" not in str(err.value), (key, bad)


def test_every_integer_field_refuses_bools_and_fractions():
    import robotprint as rp

    sc = rp.load_scenario("assignment")
    for key in ("bed.pixels", "numerics.release_interval", "numerics.max_steps",
                "numerics.max_droplets"):
        for bad in (True, 2.5, 10.0, "10"):
            with pytest.raises(rp.InputError, match=key.replace(".", r"\.")):
                sc.with_overrides({key: bad})


def test_a_utf8_bom_is_accepted(tmp_path):
    import robotprint as rp

    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + b"[arm]\nrates = [1.0, 2.0, 3.0]\n")
    assert rp.load_scenario(path).arm.rates == (1.0, 2.0, 3.0)


def test_raising_max_droplets_admits_a_big_run():
    import robotprint as rp

    sc = rp.load_scenario("assignment")
    with pytest.raises(rp.InputError, match="numerics.max_droplets = 10000000"):
        sc.with_overrides({"numerics.dt": 1e-7})
    big = sc.with_overrides({"numerics.max_droplets": 10**8, "numerics.max_memory": 64.0,
                             "numerics.dt": 1e-7})
    assert big.droplet_count() == 3 * 10**7  # validated, not run


def test_overflowing_temperatures_reach_no_result_as_nan(workdir, monkeypatch, capsys):
    """A bed charge of -1e10 C hits the bed at absurd speeds: every droplet is reported
    as failed, none is dropped and no number of the result is NaN; at the command line a
    run none of whose droplets could be integrated is an error, and nothing is written."""
    import robotprint as rp

    sc = rp.load_scenario("assignment", [*SMALL[1::2], "bed.pixel_charge=-1e10"])
    result = rp.simulate(sc)
    assert result.status.size == sc.droplet_count()
    assert result.summary()["outcomes"]["integration failed"] == result.status.size
    result.save(workdir / "api")
    with np.load(workdir / "api" / "result.npz") as data:
        for name in data.files:
            if data[name].dtype.kind == "f":
                assert np.isfinite(data[name]).all(), name
    code, _, err = run_cli(["simulate", "assignment", "--out", "o", *SMALL, "--no-compare",
                            "--export", "mat", "--set", "bed.pixel_charge=-1e10"],
                           monkeypatch, capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "no droplet could be integrated" in lines[0]
    assert "numerics.max_steps" in lines[0] and "raise contact.stiffness" in lines[0]
    assert not (workdir / "o").exists()


def test_a_figure_matplotlib_cannot_draw_ends_in_one_line_and_keeps_the_results(
        workdir, monkeypatch, capsys):
    """A bed 1e308 m wide is a valid float whose axis Matplotlib cannot tick (its range
    overflows): the run ends with exit 1 and one line naming the figure, not a
    traceback, and the results written before it stay, under a manifest marked failed."""
    import robotprint as rp

    code, out, err = run_cli(SIM + ["--set", "bed.size=1e308", "--no-compare"],
                             monkeypatch, capsys)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1, err
    assert lines[0].startswith("robotprint: error: cannot draw '"), lines[0]
    assert "Matplotlib" in lines[0] and "the results written before it are in 'o'" in lines[0]
    assert rp.Result.load(workdir / "o").scenario.bed.size == 1e308
    assert json.loads((workdir / "o" / "manifest.json").read_text())["status"] == "failed"
    code, _, err = run_cli(SIM + ["--set", "bed.size=1e308", "--no-compare", "--no-figures",
                                  "--animate", "gif", "--frames", "2", "--out", "anim"],
                           monkeypatch, capsys)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1, err  # the animation draws its frames itself
    assert lines[0].startswith("robotprint: error: cannot draw 'print.gif'"), lines[0]
    assert not (workdir / "anim" / "print.gif").exists()


@pytest.mark.parametrize("setting, words", [
    ("numerics.domain_radius=1e-6", "left the domain): widen numerics.domain_radius (m, about "
     "the origin)"),
    ("numerics.settling_time=0.002", "not landed in time): give them longer to fall "
     "(numerics.settling_time)"),
])
def test_a_run_in_which_no_droplet_lands_says_what_to_change(workdir, monkeypatch, capsys,
                                                             setting, words):
    """Valid settings under which every droplet ends otherwise than landed: the run writes
    its results (exit 0) and one warning line gives the outcomes and the field to change."""
    import robotprint as rp

    code, _, err = run_cli(["simulate", "assignment", "--out", "o", "--set",
                            "numerics.duration=0.03", "--set", setting, "--no-compare",
                            "--no-figures"], monkeypatch, capsys)
    count = rp.Result.load(workdir / "o").count
    assert code == 0 and err.splitlines() == [
        f"robotprint: warning: no droplet landed ({count} {words}"], err


def test_the_stability_limits_of_the_fixed_step_schemes_on_the_real_axis():
    """|R(-x)| <= 1 up to x = 2 for explicit Euler (R = 1 + z) and Heun's method
    (R = 1 + z + z^2/2), and up to 2.7852935634 for classical RK4 (R = 1 + z + ... +
    z^4/24; its real root of |R| = 1), to the 1e-3 of the scan."""
    from robotprint.forward import real_stability_limit
    from robotprint.integrate.schemes import get_scheme

    for name, expected in (("seed", 2.0), ("rk4", 2.7852935634)):
        tableau = get_scheme(name).tableau
        assert abs(real_stability_limit(tableau.a, tableau.b) - expected) <= 1e-3, name
    heun = real_stability_limit(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0.5, 0.5]))
    assert abs(heun - 2.0) <= 1e-3


@pytest.mark.parametrize("scheme, settings, words", [
    # R = 1e-7 m: tau = 2 rho R^2 / (9 mu) = 4.01e-7 s, against dt = 1e-3 s
    ("seed", ["droplet.radius=1e-7"], "numerics.dt = 0.001 s is 2.49e+03 times the droplets' "
     "drag relaxation time m/(6 pi mu R) = 4.01e-07 s, beyond the seed scheme's stable 2: its "
     "steps amplify the velocity rather than relax it, so the flights are not physical; give "
     "numerics.dt well below 8.02e-07 s (faster flights relax faster still) or "
     "numerics.scheme = dopri5"),
    # the seed's own particle charge pulls the droplets to the bed in two or three steps
    ("seed", ["material.charge_density=[0.0, 1e3]"], "landed droplets landed within 10 steps "
     "of numerics.dt = 0.001 s, too few for the seed scheme to follow their speeds, heating "
     "and landing points; lower numerics.dt or give numerics.scheme = dopri5"),
    # R = 3 um: dt = 2.77 tau, inside rk4's 2.785 at Stokes' rate, but Chow's drag at the
    # flight's Re relaxes faster: the steps diverge, which the temperatures show
    ("rk4", ["droplet.radius=3e-6", "physics.electric=off"], "of the 30 droplets end at "
     "temperatures at or below 0 K (down to "),
])
def test_a_fixed_step_too_long_for_the_flights_is_named_in_a_warning(
        workdir, monkeypatch, capsys, scheme, settings, words):
    """A fixed step its drag makes unstable (tiny droplets: a review found them 'left the
    domain' at -1e22 K), or flights of two or three steps (landing temperatures of 8600 K
    where dopri5 gives 548 K): the run still writes, and warns."""
    sets = [arg for setting in settings for arg in ("--set", setting)]
    code, _, err = run_cli(["simulate", "assignment", "--out", "o", "--scheme", scheme,
                            *SMALL, *sets, "--no-compare", "--no-figures"], monkeypatch, capsys)
    lines = err.splitlines()
    assert code == 0 and any(words in line for line in lines), err
    assert all(line.startswith("robotprint: warning: ") for line in lines)
    assert not any("no droplet landed" in line for line in lines)  # the cause is named
    code, _, err = run_cli(["simulate", "assignment", "--out", "fine", "--scheme", scheme,
                            *SMALL, "--no-compare", "--no-figures"], monkeypatch, capsys)
    assert code == 0 and err == ""


def test_droplets_that_could_not_be_integrated_are_named_in_a_warning(workdir, monkeypatch,
                                                                      capsys):
    """24 steps are too few for some of dopri5's flights: those droplets fail, the others
    land, and the run says how many failed and why, in one line, and still writes."""
    import robotprint as rp
    from robotprint.integrate.status import FAILED_CAUSES

    code, out, err = run_cli(["simulate", "assignment", "--out", "o", *SMALL,
                              "--set", "numerics.max_steps=24", "--no-compare",
                              "--no-figures"], monkeypatch, capsys)
    outcomes = rp.Result.load(workdir / "o").summary()["outcomes"]
    failed = outcomes.get("integration failed", 0)
    assert code == 0 and 0 < failed < sum(outcomes.values())
    assert err.splitlines() == [
        f"robotprint: warning: {failed} droplets could not be integrated ({FAILED_CAUSES}); "
        "they are reported as 'integration failed'"]
    assert f"{failed} integration failed" in out


def test_a_study_or_a_design_scored_on_droplets_that_could_not_be_integrated_says_so(
        workdir, monkeypatch, capsys):
    """The tolerance study and the full model's optimizer score a droplet that could not be
    integrated at its last finite state; they said nothing of it (Pi = 3.5 with every
    droplet failed). Each now counts them and warns in one line."""
    import robotprint as rp
    from robotprint.integrate.status import FAILED, FAILED_CAUSES

    few = [*SMALL, "--set", "numerics.max_steps=24"]
    code, out, err = run_cli(["tolerance", "assignment", "--out", "t", *few, "--samples", "3"],
                             monkeypatch, capsys)
    summary = json.loads((workdir / "t" / "tolerance.json").read_text())
    failed = summary["with"]["failed_droplets"] + summary["without"]["failed_droplets"]
    sc = rp.load_scenario("assignment", [*SMALL[1::2], "numerics.max_steps=24"])
    nominal = [np.count_nonzero(rp.simulate(sc, field=field).status == FAILED)
               for field in (True, False)]
    assert code == 0 and summary["with"]["failed_droplets"] >= nominal[0] > 0
    assert summary["without"]["failed_droplets"] >= nominal[1]
    assert err.splitlines() == [
        f"robotprint: warning: {failed} droplets of the 8 prints could not be integrated "
        f"({FAILED_CAUSES}); the study scores them at their last finite states "
        "(tolerance.json: failed_droplets)"]
    (workdir / "d.toml").write_text(
        'name = "few-steps"\nscenario = "assignment"\nset = ["numerics.duration = 0.05", '
        '"numerics.max_steps = 10", "numerics.scheme = \'seed\'"]\n[objective]\n'
        'model = "full"\n[parameters]\n"arm.rates[2]" = [8.0, 12.0]\n[ga]\npopulation = 6\n'
        'parents = 2\ngenerations = 2\n[refine]\nenabled = false\n')
    target = np.ones((rp.load_scenario("assignment", ["numerics.duration=0.05"])
                      .release_times().size, 3))
    target[:, 1] = 0.0  # on the bed's plane
    result = rp.optimize(str(workdir / "d.toml"), target, out=workdir / "d")
    best = json.loads((workdir / "d" / "best.json").read_text())
    count = target.shape[0]
    assert best["warnings"] == result.warnings == [
        f"{count} of the best design's {count} droplets did not land ({count} integration "
        f"failed): Pi scores each at its last state (integration failed: {FAILED_CAUSES})"]


def test_late_bad_input_removes_the_folders_the_run_made_and_only_those(
        workdir, monkeypatch, capsys):
    """The scheduler is found unreachable after the folder is taken: the run undoes
    ``a/b/o`` and ``a/b``, which it made, and keeps ``a``, which it found."""
    pytest.importorskip("dask.distributed")
    from robotprint.parallel import DaskExecutor

    monkeypatch.setattr(DaskExecutor, "connect_timeout", 1.0)
    (workdir / "a").mkdir()
    (workdir / "a" / "kept.txt").write_text("mine\n")
    before = sorted(workdir.rglob("*"))
    code, _, err = run_cli(["optimize", "part2", "--target", "target.npz", "--out", "a/b/o",
                            "--dask-scheduler", "tcp://127.0.0.1:1"], monkeypatch, capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1
    assert lines[0].startswith("robotprint: error: --dask-scheduler: cannot reach the "
                               "scheduler at 'tcp://127.0.0.1:1'")
    assert sorted(workdir.rglob("*")) == before  # a's own time changed, not what it holds


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("optimizer", ["ga", "cma", "de"])
def test_best_json_is_valid_json_when_no_design_can_be_scored(tmp_path, optimizer):
    """Rates near 1e300 rad/s overflow the free-fall closed form: every cost is NaN, said
    in the run's warning, not in NumPy's overflow warnings (nor in cma's). CMA-ES and
    differential evolution ended in a TypeError, holding no design."""
    import robotprint as rp
    from robotprint.design.space import load_design
    from robotprint.io import course_target

    path = tmp_path / "d.toml"
    path.write_text('[parameters]\n"arm.rates[0]" = [1e300, 1e301]\n'
                    '"extrusion.velocity[1]" = [-1.6, -0.8]\n'
                    '[ga]\npopulation = 6\nparents = 2\ngenerations = 2\n')
    result = rp.optimize(load_design(path), course_target(), out=tmp_path / "o",
                         optimizer=optimizer)

    def refuse(name):
        raise ValueError(name)

    best = json.loads((tmp_path / "o" / "best.json").read_text(), parse_constant=refuse)
    assert best["cost"] is None and any("could be scored" in w for w in best["warnings"])
    if optimizer == "ga":  # the others keep no checkpoint
        json.loads((tmp_path / "o" / "checkpoint.json").read_text(), parse_constant=refuse)
    assert not np.isfinite(result.cost)


#: A child that runs the command line with Ctrl-C arriving as the optimizer starts (the
#: interrupt ends the process with os._exit, so it cannot be caught in this one). Python
#: leaves SIGINT ignored where it started ignored (a shell's background job), so the
#: child sets Python's own handler first.
_CTRL_C_AT_START = """
import os, signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)
import robotprint.design.optimize
from robotprint import cli

def interrupted(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(60)

robotprint.design.optimize.optimize = interrupted
sys.argv = ["robotprint", *sys.argv[1:]]
cli.main()
"""


@pytest.mark.parametrize("optimizer", ["ga", "cma"])
def test_a_run_interrupted_before_its_first_checkpoint_names_the_command_to_rerun(
        workdir, optimizer):
    """Ctrl-C before a first generation (or under an optimizer that keeps no checkpoint)
    left a folder where both next steps were refused: --resume (no checkpoint) and a
    plain rerun (an earlier run's manifest). The line now gives the command that runs
    again, with --force, and --resume there says to use it."""
    import shlex
    import subprocess

    args = ["optimize", "part2", "--target", "target.npz", "--out", "o", "--generations",
            "2", "--optimizer", optimizer]
    child = subprocess.run([sys.executable, "-c", _CTRL_C_AT_START, *args], cwd=workdir,
                           capture_output=True, text=True, timeout=300)
    assert child.returncode == 130, child.stderr
    line = child.stderr.strip().splitlines()[-1]
    again = shlex.split(line.split("run it again: ")[1])
    assert again[0] == "robotprint" and again[1:] == [*args, "--force"], line
    # in children too: a run's identity holds the registered laws, which other tests
    # here add to this process
    if optimizer == "ga":
        resumed = subprocess.run([sys.executable, "-m", "robotprint", *args, "--resume"],
                                 cwd=workdir, capture_output=True, text=True, timeout=300)
        assert resumed.returncode == 2, resumed.stderr
        assert "run with --force instead to start afresh" in resumed.stderr, resumed.stderr
    rerun = subprocess.run([sys.executable, "-m", "robotprint", *again[1:]], cwd=workdir,
                           capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr


def test_interrupt_during_validation_says_so(monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("robotprint.cli.load_scenario", interrupted)
    code, _, err = run_cli(["show", "assignment"], monkeypatch, capsys)
    assert code == 130 and "interrupted" in err



def test_interrupt_while_the_command_line_loads_says_so(monkeypatch, capsys):
    class Interrupting:  # a Ctrl-C in the middle of importing the command line
        def find_spec(self, name, path=None, target=None):
            if name == "robotprint.cli":
                raise KeyboardInterrupt
            return None

    from robotprint import console

    monkeypatch.delitem(sys.modules, "robotprint.cli")
    monkeypatch.setattr(sys, "meta_path", [Interrupting(), *sys.meta_path])
    with pytest.raises(SystemExit) as done:
        console.main()
    err = capsys.readouterr().err
    assert done.value.code == 130 and err == "robotprint: interrupted (nothing was written)\n"


def test_python_arguments_are_refused_by_name_before_a_folder_is_made(tmp_path):
    """rp.optimize and rp.simulate check their numbers as the command line does, and a
    target array with a NaN is refused as a file with one is (it was "every point is at
    the origin"); nothing is written."""
    from robotprint.io import course_target

    target = course_target()
    out = tmp_path / "o"
    for arguments, words in (({"seed": -1}, "seed: must be a whole number >= 0, got -1"),
                             ({"seed": 1.5}, "seed: must be a whole number >= 0, got 1.5"),
                             ({"seed": "3"}, "seed: must be a whole number >= 0, got '3'"),
                             ({"seed": True}, "seed: must be a whole number >= 0, got True"),
                             ({"workers": 0}, "workers: must be a whole number >= 1 or None"),
                             ({"threads": 2.5}, "threads: must be a whole number >= 1 or None")):
        with pytest.raises(rp.InputError, match=re.escape(words)):
            rp.optimize("part2", target, out=out, **arguments)
        assert not out.exists()
    nan = target.copy()
    nan[5, 1] = np.nan
    with pytest.raises(rp.InputError, match=re.escape("target: the points hold non-finite "
                                                      "values (inf or nan)")):
        rp.optimize("part2", nan, out=out)
    assert not out.exists()
    for threads in (0, -1, True):
        with pytest.raises(rp.InputError, match="threads: must be a whole number >= 1"):
            rp.simulate("assignment", threads=threads)
    with pytest.raises(rp.InputError, match=r"^target: give an \(N, 3\) array of points \(m\) "
                       "or a target file, got NoneType$"):
        rp.optimize("part2", None, out=out)
    assert not out.exists()
    # arrays are checked as files are: the shape named, complex and text values refused
    for array, words in ((np.array(1.0), "target: the points must be N x 3 (x, y, z of each "
                                         "droplet), got shape ()"),
                         (target[:, 0], "must be N x 3 (x, y, z of each droplet), got shape "
                                        "(3000,)"),
                         (target.T, "got shape (3, 3000)"),
                         (target * (1 + 1j), "target: the points hold complex numbers"),
                         (target.astype(str), "target: the points hold <U"),
                         (target[:1], "target: has 1 droplet, the design releases 3000"),
                         (target[:0], "target: no points given (an array of shape (0, 3))")):
        with pytest.raises(rp.InputError, match=re.escape(words)):
            rp.optimize("part2", array, out=out)
        assert not out.exists()
    from robotprint.io import checked_target

    with pytest.raises(rp.InputError, match="not rows of different lengths"):
        checked_target([[0.1, 0.0, 0.2], [0.1, 0.0]])
    # an array of Python floats is numbers, as it was
    np.testing.assert_array_equal(checked_target(target.astype(object), 3000), target)
    for call in (lambda: rp.load_scenario(None), lambda: rp.simulate(None)):
        with pytest.raises(rp.InputError, match="^scenario: give a preset name or a TOML path, "
                           "got None$"):
            call()
    # overrides as one string (it was read a character at a time) or (key, value) pairs
    sc = rp.load_scenario("assignment", "arm.rates[0]=1")
    assert sc.arm.rates[0] == 1.0
    assert sc.with_overrides([("numerics.dt", 2e-3)]).numerics.dt == 2e-3
    assert sc.with_overrides(("numerics.dt", 2e-3)).numerics.dt == 2e-3  # one pair
    assert sc.with_overrides(("numerics.dt=2e-3", "arm.rates[0]=2")).arm.rates[0] == 2.0

    class Where(os.PathLike):  # a path of the user's own kind (os.PathLike)
        def __init__(self, path: Path) -> None:
            self.path = path

        def __fspath__(self) -> str:
            return str(self.path)

    written = tmp_path / "mine.toml"
    written.write_text(sc.to_toml())
    assert rp.load_scenario(Where(written)).arm.rates[0] == 1.0
    np.savez(tmp_path / "t.npz", landing_position=target)
    with pytest.raises(rp.InputError, match="^optimizer: 'bogus' is not"):  # read, then
        rp.optimize("part2", Where(tmp_path / "t.npz"), optimizer="bogus")  # the optimizer
    with pytest.raises(rp.InputError, match="^target: no such file"):
        rp.optimize("part2", Where(tmp_path / "missing.npz"))
    with pytest.raises(rp.InputError, match="^overrides: 3 is neither 'section.key=value' nor "
                       r"a \(key, value\) pair$"):
        sc.with_overrides([3])


def test_a_string_for_a_number_is_told_to_lose_its_quotes_only_if_it_is_one():
    """By TOML's rules, which --set's values follow: "1." and ".5" are no TOML numbers
    (--set reads them as strings, so no quotes were written), "0x10" and "nan" are."""
    import robotprint as rp

    sc = rp.load_scenario("assignment")
    for given, hint in (("0.002", True), ("abc", False), ("1e-3", True), ("", False),
                        ("1.", False), (".5", False), ("0x10", True), ("nan", True),
                        ("true", False), ("Infinity", False), ("1\nw = 2", False),
                        ("[" * 2000, False)):
        with pytest.raises(rp.InputError) as err:
            sc.with_overrides({"droplet.radius": given})
        message = str(err.value)
        assert "droplet.radius: must be a number, not a string" in message, message
        assert ("(write it without quotes)" in message) == hint, message
    # an integer field: "1.5" loses its quotes only to be refused again
    for given, hint in (("10", True), ("1.5", False)):
        with pytest.raises(rp.InputError) as err:
            sc.with_overrides({"numerics.max_steps": given})
        assert ("(write it without quotes)" in str(err.value)) == hint, str(err.value)
    # on the command line: a value that is no TOML number arrives as a string
    proc = subprocess.run([sys.executable, "-m", "robotprint", "show", "assignment", "--set",
                           "droplet.radius=1."], capture_output=True, text=True)
    assert proc.returncode == 2 and "not a string (got '1.')" in proc.stderr, proc.stderr
