"""Mutation testing of the physics: does the test suite notice a misread law?

Each mutant below is one plausible misreading of the model (a flipped sign, a moved band
edge, a dropped term, R for D, the other bound, a tableau typo, ...) written
consistently into one file of ``src/robotprint``. For each mutant this tool

1. copies the package's sources from the worktree to a scratch folder (``--scratch``,
   default ``$TMPDIR/robotprint-mutants-$UID``) and applies the mutant's text
   replacements there (each replacement must match exactly the stated number of times,
   so a mutant that no longer applies is reported, not silently skipped);
2. runs ``python -m pytest -q -x -p no:warnings`` on the physics tests with
   ``PYTHONPATH`` pointing at the scratch copy (the most relevant test file first, so a
   kill comes early);
3. records ``killed`` (a test failed: the first failing test is named), ``SURVIVED`` (every
   test passed), ``timeout`` (counted as killed) or ``broken`` (the mutant did not apply
   or pytest could not run);
4. puts the scratch copy back to the worktree's sources.

The worktree's own files are never written, so an interrupted run (Ctrl-C, SIGTERM, a
crash) leaves ``src/`` as it was; the scratch copy is restored in a ``finally`` too.

Usage::

    python tools/mutants.py                 # every mutant, then the table
    python tools/mutants.py --only NAME     # one mutant (repeatable)
    python tools/mutants.py --list          # the mutants and what each changes
    python tools/mutants.py --check         # only check that every mutant applies

The environment's ``ROBOTPRINT_CACHE_DIR`` and ``NUMBA_CACHE_DIR`` are passed on. Each
mutant, and each restore, changes the sources' hash, so each mutant's test run compiles
the package's kernels and the composed ones afresh (the package drops the cached ones,
``robotprint._kernel_cache``): from a few seconds to about two minutes a mutant.

An equivalent mutant (a change that cannot alter any result) would be listed with
``equivalent=...`` saying why; the ``whitaker`` viscosity ratio is one: robotprint takes
mu_s = mu (errata E11), so (mu / mu_s)^(1/4) = 1 and dropping it is no change at all;
it is therefore not in the list.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "robotprint"
PHYSICS = "tests/test_physics.py"
SCHEMES = "tests/test_schemes.py"
SUBMODELS = "tests/test_submodels.py"
GAPS = "tests/test_core_gaps.py"
TESTS = (PHYSICS, SCHEMES, SUBMODELS, GAPS)


@dataclass(frozen=True)
class Mutant:
    """One misreading: ``edits`` are (old, new, count) replacements in ``path``."""

    name: str
    path: str  # relative to src/robotprint
    what: str
    edits: tuple[tuple[str, str, int], ...]
    first: str = PHYSICS  # the test file most likely to kill it, run first
    equivalent: str = ""


def _m(name, path, what, *edits, first=PHYSICS):
    return Mutant(name, path, what, tuple((o, n, c) for o, n, c in edits), first)


_STILL_AIR = ("ux = p[0] - vx\n    uy = p[1] - vy\n    uz = p[2] - vz",
              "ux = -vx\n    uy = -vy\n    uz = -vz", 1)

MUTANTS: list[Mutant] = [
    # ---- drag -------------------------------------------------------------------------------
    _m("drag-still-air", "physics/drag.py",
       "Chow drag on the droplet's own velocity, u = -v (air velocity dropped, E6)",
       _STILL_AIR),
    _m("chow-band-edge-1000", "physics/drag.py",
       "the 24/Re^0.646 band runs to Re = 1000 instead of 400",
       ("if band <= 400.0:", "if band <= 1000.0:", 1)),
    _m("chow-stokes-diameter", "physics/drag.py",
       "the Stokes band as 6 pi mu D u (D for R): twice the force",
       ("k = 6.0 * mu * p[6] / radius", "k = 12.0 * mu * p[6] / radius", 1)),
    _m("reynolds-radius", "physics/drag.py",
       "Re = R rho |u| / mu (R for D) in the drag",
       ("reynolds = 2.0 * radius * rho * speed / mu", "reynolds = radius * rho * speed / mu", 1)),
    _m("drag-area-diameter", "physics/drag.py",
       "frontal area pi D^2 instead of pi R^2 in Chow's drag",
       ("math.pi * radius**2 / droplet.mass, misprint",
        "math.pi * (2 * radius)**2 / droplet.mass, misprint", 1)),
    # ---- gravity and fields -------------------------------------------------------------------
    _m("gravity-up", "physics/gravity.py",
       "g pointing up (the assignment's sign, E4)",
       ("    return scenario.fields.gravity",
        "    return [-g for g in scenario.fields.gravity]", 1)),
    _m("coulomb-inverse-r", "physics/electrostatics.py",
       "pixel field q_p (r - r_p) / (4 pi eps r^2): falls off as 1/r (the assignment's form, E5)",
       ("s = q / (r2 * np.sqrt(r2))", "s = q / r2", 1)),
    _m("coulomb-no-4pi", "physics/coulomb.py",
       "pixel field without the 4 pi: q_p / (eps r^2)",
       ("weights[mask] / (4.0 * math.pi * EPSILON_0)", "weights[mask] / EPSILON_0", 1)),
    _m("softening-a-not-a2", "physics/model.py",
       "softening: |r - r_p|^2 + a instead of + a^2 (a = 1 um acts as 1 mm)",
       ("softening2=float(scenarios[0].bed.softening_length ** 2)",
        "softening2=float(scenarios[0].bed.softening_length)", 1)),
    _m("lorentz-b-cross-v", "physics/lorentz.py",
       "Lorentz force q B x v instead of q v x B",
       ("return qm * (vy * bz - vz * by), qm * (vz * bx - vx * bz), qm * (vx * by - vy * bx)",
        "return qm * (vz * by - vy * bz), qm * (vx * bz - vz * bx), qm * (vy * bx - vx * by)",
        1)),
    _m("magnetic-G-B", "physics/magnetic.py",
       "magnetic force 2 gamma G B instead of 2 gamma G^T B (the printed form, E8)",
       ("c * (bx * p[4] + by * p[7] + bz * p[10]),\n"
        "        c * (bx * p[5] + by * p[8] + bz * p[11]),\n"
        "        c * (bx * p[6] + by * p[9] + bz * p[12]),",
        "c * (bx * p[4] + by * p[5] + bz * p[6]),\n"
        "        c * (bx * p[7] + by * p[8] + bz * p[9]),\n"
        "        c * (bx * p[10] + by * p[11] + bz * p[12]),", 1)),
    _m("magnetic-no-factor-2", "physics/magnetic.py",
       "magnetic force gamma G^T B: the 2 of grad(B.B) = 2 G^T B dropped (in the packing)",
       ("[2.0 * scenario.droplet.magnetic_coefficient / droplet.mass",
        "[scenario.droplet.magnetic_coefficient / droplet.mass", 1)),
    _m("efield-no-charge", "physics/external_field.py",
       "E^ext taken as an acceleration: q/m missing",
       ("return p[0] * p[1], p[0] * p[2], p[0] * p[3]", "return p[1], p[2], p[3]", 1)),
    _m("efield-sign", "physics/external_field.py",
       "force -q E^ext (sign flipped)",
       ("return p[0] * p[1], p[0] * p[2], p[0] * p[3]",
        "return -p[0] * p[1], -p[0] * p[2], -p[0] * p[3]", 1)),
    # ---- heat -------------------------------------------------------------------------------
    _m("radiation-no-ambient", "physics/thermal.py",
       "radiation eps sigma A theta^4: the ambient theta_amb^4 dropped",
       ("return -p[1] * (p[0] * (t2 * t2 - a2 * a2))", "return -p[1] * (p[0] * (t2 * t2))", 1)),
    _m("whitaker-still-air", "physics/thermal.py",
       "Whitaker's Re from the droplet's own speed |v| (air velocity dropped)",
       _STILL_AIR),
    _m("whitaker-h-over-R", "physics/thermal.py",
       "Whitaker h = Nu k_f / R instead of Nu k_f / (2R)",
       ("return nusselt * k_air / (2.0 * radius)", "return nusselt * k_air / radius", 1)),
    _m("drag-heating-sign", "physics/thermal.py",
       "drag heating cools: -gamma F_drag . u",
       ("return p[0] * (dax * (p[1] - vx)", "return -p[0] * (dax * (p[1] - vx)", 1)),
    _m("drag-heating-still-air", "physics/thermal.py",
       "drag heating as the drag's power on the droplet, -F_drag . v (u = v^f - v misread)",
       ("dax * (p[1] - vx) + day * (p[2] - vy) + daz * (p[3] - vz)",
        "dax * (-vx) + day * (-vy) + daz * (-vz)", 1)),
    _m("conduction-sphere-area", "physics/thermal.py",
       "conduction through the sphere's surface 4 pi R^2 instead of the base pi R^2",
       ("return math.pi * radius**2, math.pi * radius**2 + 2",
        "return 4.0 * math.pi * radius**2, math.pi * radius**2 + 2", 1)),
    _m("conduction-depth-L", "physics/thermal.py",
       "conduction over d = L (the cylinder's height) instead of L/2",
       ("contact_depth or height / 2.0", "contact_depth or height", 1)),
    # ---- materials ----------------------------------------------------------------------------
    _m("hs-bounds-swapped", "physics/materials.py",
       "hashin_shtrikman returns (upper, lower)",
       ("    return lower, upper\n", "    return upper, lower\n", 1)),
    _m("hs-option-inverted", "physics/materials.py",
       "conductivity_bound = 'lower' picks the upper bound and vice versa",
       ('conductivity=lower if material.conductivity_bound == "lower" else upper',
        'conductivity=upper if material.conductivity_bound == "lower" else lower', 1)),
    _m("exact-rule-heat-capacity", "physics/materials.py",
       "under thermal_mass_rule = exact, C is still the volume average (m C and C disagree)",
       ("heat_capacity = thermal_mass / (density * volume)",
        "heat_capacity = mixture(c_1, c_2, nu_2)", 1)),
    # ---- the arm ------------------------------------------------------------------------------
    _m("arm-velocity-sign", "physics/kinematics.py",
       "dispenser vx with +L3 w3 cos th3 read as -L3 w3 cos th3 (a lost sign, E1)",
       ("l2 * w2 * s2 + l3 * w3 * c3,", "l2 * w2 * s2 - l3 * w3 * c3,", 1)),
    # ---- schemes and landing ----------------------------------------------------------------
    _m("rk4-equal-weights", "integrate/schemes.py",
       "rk4 weights (1/4, 1/4, 1/4, 1/4) instead of (1/6, 1/3, 1/3, 1/6)",
       ("np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])", "np.array([1 / 4, 1 / 4, 1 / 4, 1 / 4])", 1),
       first=SCHEMES),
    _m("dopri5-b-typo", "integrate/schemes.py",
       "dopri5 weight b3 = 500/1131 instead of 500/1113",
       ("np.array([35 / 384, 0.0, 500 / 1113,", "np.array([35 / 384, 0.0, 500 / 1131,", 1),
       first=SCHEMES),
    _m("dopri5-error-typo", "integrate/schemes.py",
       "dopri5 error weight e1 = 71/5760 instead of 71/57600 (the estimate no longer O(h^5))",
       ("np.array([71 / 57600,", "np.array([71 / 5760,", 1), first=SCHEMES),
    _m("seed-clamp-below", "integrate/driver.py",
       "seed's clamp lands a droplet found at y <= 0 without putting it on y = 0",
       ("elif state[r, 1] <= 0.0:\n                state[r, 1] = 0.0\n",
        "elif state[r, 1] <= 0.0:\n", 1), first=SCHEMES),
    _m("landing-one-secant", "integrate/driver.py",
       "landing located by one linear interpolation of y over the step (no Newton)",
       ("if abs(y) <= 1e-14 or hi - lo <= 1e-15 * full:", "if True:", 1), first=SCHEMES),
    _m("landing-y-not-zeroed", "integrate/driver.py",
       "the located landing state keeps its y (|y| <= 1e-14) instead of y = 0 exactly",
       ("    out[row, 1] = 0.0\n    return used, evals", "    return used, evals", 1),
       first=SCHEMES),
    # ---- found surviving by a review (2026-12-21), each killed since ----------------------
    _m("chow-band-edge-1.95e6", "physics/drag.py",
       "Chow's 0.000366 Re^0.4275 band ends at Re = 1.95e6 instead of 2e6",
       ("if band <= 2e6:", "if band <= 1.95e6:", 1)),
    _m("charge-particles-only", "physics/materials.py",
       "the droplet's charge nu_2 q_2 V: the binder's charge dropped",
       ("charge=mixture(*material.charge_density, nu_2) * volume",
        "charge=nu_2 * material.charge_density[1] * volume", 1)),
    _m("gravity-vertical-only", "physics/gravity.py",
       "gravity's horizontal components dropped",
       ("    return p[0], p[1], p[2]", "    return 0.0, p[1], 0.0", 1)),
    _m("mask-transposed", "physics/coulomb.py",
       "bed.pixel_mask read as table[x][z] in the field (every preset pattern is symmetric)",
       ('else np.asarray(scenario.bed.pixel_mask, dtype=bool).ravel(order="F"))',
        'else np.asarray(scenario.bed.pixel_mask, dtype=bool).ravel(order="C"))', 1)),
    _m("hertz-pair-radius-R", "physics/contact.py",
       "Hertz R_eff = R between droplets (R/2), in the contact and in its rest overlap",
       ("pair, s1 = one(mass / 2.0, radius / 2.0)", "pair, s1 = one(mass / 2.0, radius)", 1),
       ("fixed, s2 = one(mass, radius / 2.0)", "fixed, s2 = one(mass, radius)", 1),
       ("        r_eff = scenario.droplet.radius * (1.0 if on_bed else 0.5)",
        "        r_eff = scenario.droplet.radius", 1), first="tests/test_manybody.py"),
    _m("release-minus-extrusion", "physics/kinematics.py",
       "the droplet leaves the dispenser at v_dispenser - v_extrusion",
       ("states[..., 3:6] = velocity + dv", "states[..., 3:6] = velocity - dv", 1)),
    # ---- found surviving by a second review (2026-12-21, later), each killed since -------
    _m("lorentz-uniform-b", "physics/lorentz.py",
       "the Lorentz force's packing passes B0 alone: B(r) = B0 + G r loses G r",
       ("return [droplet.charge / droplet.mass, *field_parameters(scenario)]",
        "return [droplet.charge / droplet.mass, *field_parameters(scenario)[:3], *[0.0] * 9]",
        1)),
    _m("charge-table-transposed", "scenario.py",
       "bed.pixel_charge tables read as table[x][z] (the mask's misreading, for charges)",
       ('return np.array(charge, dtype=float).ravel(order="F")',
        'return np.array(charge, dtype=float).ravel(order="C")', 1)),
    _m("deposit-field-keeps-charge", "integrate/many.py",
       "a deposit's field keeps its whole charge; only the reported charge decays",
       ("                scale = math.exp(-(t + nodes[s] * h - reference) / tau)",
        "                scale = 1.0", 1), first="tests/test_manybody.py"),
    _m("release-from-t0", "scenario.py",
       "droplets released at t_k = (k - 1) interval dt: the first at t = 0",
       ("return np.arange(1, count + 1) * num.release_interval * num.dt",
        "return np.arange(count) * num.release_interval * num.dt", 1)),
    # ---- found surviving by a mutation review (2026-12-21, evening), each killed since ----
    _m("drag-heating-total-acceleration", "integrate/compose.py",
       "the heat laws get the whole acceleration (gravity's too) for the drag's",
       ('args = "theta, x, y, z, vx, vy, vz, dax, day, daz"',
        'args = "theta, x, y, z, vx, vy, vz, ax, ay, az"', 1)),
    _m("pair-law-cut-at-diameter", "integrate/system.py",
       "the driver's droplet pair law turns into a uniform sphere's inside 2 R, not R",
       ("    r2 = radius * radius\n", "    r2 = 4.0 * radius * radius\n", 1),
       first="tests/test_manybody.py"),
    _m("friction-cap-signed-normal", "physics/contact.py",
       "Coulomb's cap mu F_n, not mu |F_n|: under adhesion the friction pushes along",
       ("ft = min(damping * vt, p[4] * abs(normal)) / vt",
        "ft = min(damping * vt, p[4] * normal) / vt", 1), first="tests/test_manybody.py"),
    _m("deposit-decay-at-step-start", "integrate/many.py",
       "a deposit's charge held at its value at the step's start through every stage",
       ("scale = math.exp(-(t + nodes[s] * h - reference) / tau)",
        "scale = math.exp(-(t - reference) / tau)", 1), first="tests/test_manybody.py"),
]


def apply(mutant: Mutant, package: Path) -> None:
    """Write ``mutant`` into the package copy at ``package``; raise ValueError if it does
    not apply exactly."""
    path = package / mutant.path
    text = path.read_text(encoding="utf-8")
    for old, new, count in mutant.edits:
        found = text.count(old)
        if found != count:
            raise ValueError(f"{mutant.name}: {old[:50]!r} found {found} times, not {count}")
        text = text.replace(old, new)
    path.write_text(text, encoding="utf-8")


def _copy_package(scratch: Path) -> Path:
    """A fresh copy of src/robotprint under ``scratch/src`` (caches left out)."""
    target = scratch / "src" / "robotprint"
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(PACKAGE, target, ignore=shutil.ignore_patterns("__pycache__", "*.nbi",
                                                                   "*.nbc"))
    return target


def _restore(mutant: Mutant, package: Path) -> None:
    shutil.copyfile(PACKAGE / mutant.path, package / mutant.path)


def run(mutant: Mutant, scratch: Path, timeout: float, python: str) -> tuple[str, str, float]:
    """(outcome, first failing test or reason, seconds) for one mutant."""
    package = scratch / "src" / "robotprint"
    start = time.monotonic()
    try:
        apply(mutant, package)
    except ValueError as error:
        _restore(mutant, package)
        return "broken", str(error), 0.0
    tests = [mutant.first, *[t for t in TESTS if t != mutant.first]]
    env = {**os.environ, "PYTHONPATH": str(scratch / "src"),
           "ROBOTPRINT_CACHE_DIR": os.environ.get("ROBOTPRINT_CACHE_DIR", "/tmp/rpcache-mut"),
           "NUMBA_CACHE_DIR": os.environ.get("NUMBA_CACHE_DIR", "/tmp/nbcache-mut")}
    command = [python, "-m", "pytest", "-q", "-x", "-rf", "-p", "no:warnings",
               "-p", "no:cacheprovider", *tests]
    proc = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        output, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return "timeout", f"> {timeout:.0f} s", time.monotonic() - start
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise
    finally:
        _restore(mutant, package)
    seconds = time.monotonic() - start
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", output, flags=re.M)
    if proc.returncode == 0:
        return "SURVIVED", "", seconds
    if proc.returncode == 1 and failed:
        return "killed", failed[0].split(" ")[0], seconds
    tail = output.strip().splitlines()[-1] if output.strip() else f"rc {proc.returncode}"
    return "broken", tail, seconds


def _raise_interrupt(signum, frame):  # SIGTERM behaves as Ctrl-C: restore, then stop
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", action="append", default=[], metavar="NAME",
                        help="run only this mutant (repeatable)")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument("--check", action="store_true",
                        help="check that every mutant applies, run no tests")
    parser.add_argument("--timeout", type=float, default=1200.0,
                        help="seconds per mutant before it counts as killed (timeout)")
    parser.add_argument("--scratch", type=Path, default=Path(tempfile.gettempdir()) / (
        f"robotprint-mutants-{os.getuid() if hasattr(os, 'getuid') else 'user'}"))
    args = parser.parse_args(argv)
    names = {m.name for m in MUTANTS}
    unknown = [n for n in args.only if n not in names]
    if unknown:
        parser.error(f"no mutant named {', '.join(unknown)}")
    chosen = [m for m in MUTANTS if not args.only or m.name in args.only]
    if args.list:
        for m in chosen:
            print(f"{m.name:26} {m.path:24} {m.what}")
        return 0
    signal.signal(signal.SIGTERM, _raise_interrupt)
    package = _copy_package(args.scratch)
    if args.check:
        bad = 0
        for m in chosen:
            try:
                apply(m, package)
            except ValueError as error:
                print(error)
                bad += 1
            finally:
                _restore(m, package)
        print(f"{len(chosen) - bad} of {len(chosen)} mutants apply")
        return 1 if bad else 0
    rows = []
    try:
        for m in chosen:
            outcome, detail, seconds = run(m, args.scratch, args.timeout, sys.executable)
            if outcome == "SURVIVED" and m.equivalent:
                outcome, detail = "equivalent", m.equivalent
            rows.append((m, outcome, detail, seconds))
            print(f"{m.name:26} {outcome:9} {seconds:6.0f} s  {detail}", flush=True)
    except KeyboardInterrupt:
        print("interrupted: the scratch copy is restored; the worktree was never written",
              file=sys.stderr)
    finally:
        shutil.rmtree(args.scratch / "src", ignore_errors=True)
    print()
    print("| mutant | file | what it changes | result | killed by |")
    print("|---|---|---|---|---|")
    for m, outcome, detail, _ in rows:
        print(f"| {m.name} | {m.path} | {m.what} | {outcome} | {detail} |")
    survived = [r for r in rows if r[1] in ("SURVIVED", "broken")]
    print(f"\n{len(rows)} mutants: {sum(r[1] in ('killed', 'timeout') for r in rows)} killed, "
          f"{sum(r[1] == 'equivalent' for r in rows)} equivalent, "
          f"{sum(r[1] == 'SURVIVED' for r in rows)} survived, "
          f"{sum(r[1] == 'broken' for r in rows)} broken")
    return 1 if survived or len(rows) < len(chosen) else 0


if __name__ == "__main__":
    sys.exit(main())
