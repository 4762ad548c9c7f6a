"""Files in and out: targets (.mat/.npz/.csv), ParaView and MATLAB exports of results.

Results themselves are saved and loaded by :class:`robotprint.results.Result`.

Everything is written atomically (:mod:`robotprint.atomic`). Nothing written holds a NaN
or an infinity: the forward model reports a droplet it cannot follow as "integration
failed" and keeps its last finite state.
"""

from __future__ import annotations

import json
import math
import numbers
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.io

from robotprint import atomic
from robotprint.errors import InputError
from robotprint.freefall import freefall_landing
from robotprint.integrate.status import NAMES
from robotprint.scenario import load_scenario

if TYPE_CHECKING:  # pragma: no cover
    from robotprint.results import Result
    from robotprint.scenario import Scenario

#: The design that made the course's Part 2 file ``robotprint_data.mat``: the free-fall
#: model of the ``assignment`` scenario with these arm rates (rad/s) and this extrusion
#: velocity (m/s). :func:`course_target` recomputes the file from it.
COURSE_DESIGN = {"arm.rates": (5 * math.pi, 5 * math.pi, 2 * math.pi),
                 "extrusion.velocity": (0.0, -math.pi, 0.0)}

#: Units of the arrays a result carries (the ``units`` struct of the MATLAB export).
UNITS = {
    "ri": "m (3 x N landing points, the course's layout)",
    "release_time": "s", "release_position": "m", "release_velocity": "m/s",
    "landing_position": "m", "landing_velocity": "m/s", "landing_temperature": "K",
    "flight_time": "s", "landing_time": "s", "final_temperature": "K",
    "status": "code (see status_legend)", "steps": "count", "evaluations": "count",
    "wall_time": "s",
    "deposit_partner": "droplet index from 0 (-1 the bed, -2 not deposited, -3 at rest in "
    "contact)",
    "deposit_on_bed": "true where the deposit touches the bed",
    "deposit_charge": "C", "deposit_temperature": "K",
    "deposit_pairs": "droplet indices from 0 (P x 2)", "deposit_peak_interaction": "m/s^2",
    "deposit_step": "s",
}




# ---- targets --------------------------------------------------------------------------------
def load_target(path: str | Path, count: int | None = None) -> np.ndarray:
    """Read a target pattern: desired landing points in release order.

    Parameters
    ----------
    path : path-like
        ``.mat`` with a variable ``ri`` (3 x N, the course's format), ``.npz`` with ``ri``
        (3 x N) or ``landing_position`` (N x 3), or ``.csv`` with N rows of x, y, z
        (a header line, blank lines and lines starting with ``#`` are allowed).
    count : int, optional
        The number of droplets the design releases; a different N is an error.

    Returns
    -------
    (N, 3) float64, m

    Raises
    ------
    InputError
        Missing, unreadable or empty file, a folder, no ``ri``, wrong shape, wrong count,
        complex or non-finite values, or points Pi cannot be scored against
        (:func:`checked_target`).
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"target: '{path}' is a folder, not a target file")
    if not path.exists():
        raise InputError(f"target: no such file '{path}'")
    if not path.is_file():
        raise InputError(f"target: '{path}' is not a regular file (a device or a pipe); "
                         "give a .mat, .npz or .csv file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".mat":
            data = scipy.io.loadmat(path)
            if "ri" not in data:
                raise InputError(f"target: '{path}' has no variable 'ri' (3 x N landing points)")
            if dict((n, c) for n, _, c in scipy.io.whosmat(path)).get("ri") == "logical":
                raise InputError(f"target: '{path}' holds 'ri' as logical values, not numbers")
            points = _from_3xn(real_points(data["ri"], source=path), path)
        elif suffix == ".npz":
            if not zipfile.is_zipfile(path):
                raise InputError(f"target: '{path}' is not an .npz file (not a zip archive "
                                 "of NumPy arrays)")
            with np.load(path) as data:
                if "ri" in data:
                    points = _from_3xn(real_points(data["ri"], source=path), path)
                elif "landing_position" in data:
                    points = real_points(data["landing_position"], source=path)
                else:
                    raise InputError(f"target: '{path}' has neither 'ri' nor 'landing_position'")
        elif suffix == ".csv":
            points = _read_csv(path)
        else:
            raise InputError(f"target: '{path}' must be .mat, .npz or .csv")
    except InputError:
        raise
    except ValueError as exc:
        if "allow_pickle" not in str(exc):
            raise InputError(f"target: cannot read '{path}': {exc}") from None
        raise InputError(f"target: '{path}' holds Python objects, not arrays of numbers "
                         "(robotprint does not unpickle files)") from None
    except Exception as exc:  # a corrupt file, whatever the reader raises
        raise InputError(f"target: cannot read '{path}': {exc}") from None
    return checked_target(points, count, source=str(path))


def checked_target(points: Any, count: int | None = None,
                   source: str | None = None) -> np.ndarray:
    """Target points as an (N, 3) float64 array (m), or one line naming what is wrong.

    Parameters
    ----------
    points : array_like (N, 3), m
        Real numbers.
    count : int, optional
        The number of droplets the design releases; N must equal it.
    source : str, optional
        The file the points came from, for the message.

    Raises
    ------
    InputError
        Complex or non-numeric values, another shape, no points, another count than
        ``count``, or points Pi cannot be scored against: so far out that the sum of
        their distances from the origin (Pi's denominator) overflows, so near that it
        underflows, or all at the origin.
    """
    subject, holds = _subject(source)
    array = real_points(points, source=source)
    if array.ndim != 2 or array.shape[1] != 3:
        raise InputError(f"{subject} must be N x 3 (x, y, z of each droplet), got shape "
                         f"{array.shape}")
    if array.shape[0] == 0:
        raise InputError(f"target: '{source}' holds no points" if source else
                         "target: no points given (an array of shape (0, 3))")
    array = np.ascontiguousarray(array)
    if not np.isfinite(array).all():
        raise InputError(f"{subject} {holds} non-finite values (inf or nan)")
    # Pi's denominator, the sum of the points' distances from the origin, must be > 0 and
    # finite
    with np.errstate(over="ignore"):
        total = float(np.linalg.norm(array, axis=-1).sum())
    if not math.isfinite(total):
        raise InputError(f"target: the points lie too far out (up to "
                         f"{np.abs(array).max():.3g} m): their distances from the origin, "
                         "Pi's denominator, overflow")
    if not total > 0:
        if np.any(array != 0.0):
            raise InputError(f"target: the points lie too close to the origin (at most "
                             f"{np.abs(array).max():.3g} m out): their distances from it, "
                             "Pi's denominator, underflow to 0")
        raise InputError("target: every point is at the origin, so Pi is undefined")
    if count is not None and array.shape[0] != count:
        noun = "droplet" if array.shape[0] == 1 else "droplets"
        where = f"target: '{source}'" if source else "target:"
        raise InputError(f"{where} has {array.shape[0]} {noun}, the design releases {count}")
    return array


def _subject(source: str | Path | None, name: str = "target") -> tuple[str, str]:
    """The message's subject and verb: "target: 'path'" and "holds" for a file, "target:
    the points" and "hold" for an array (``name`` in place of "target")."""
    return (f"{name}: '{source}'", "holds") if source else (f"{name}: the points", "hold")


def real_points(values: Any, name: str = "target", source: str | Path | None = None,
                layout: str = "N x 3") -> np.ndarray:
    """``values`` as a float64 array, or one line naming what is wrong.

    Parameters
    ----------
    values : array_like
        Coordinates, m. An array of Python objects is taken if every one is a real
        number (not a bool).
    name : str
        What they are, for the message ("target", "generated").
    source : str or Path, optional
        The file they came from, for the message.
    layout : str
        The shape they should have, for the message of a ragged list.

    Returns
    -------
    ndarray of float64, the shape of ``values``

    Raises
    ------
    InputError
        Rows of different lengths, masked entries, complex, boolean or other values that
        are not real numbers.
    """
    subject, holds = _subject(source, name)
    if np.ma.is_masked(values):
        raise InputError(f"{subject} {holds} masked entries; give every coordinate")
    try:
        array = np.asarray(values)
    except ValueError:  # a ragged list
        raise InputError(f"{subject} must be {layout} numbers (x, y, z of each droplet), "
                         "not rows of different lengths") from None
    if array.dtype.kind == "O":
        if not all(isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)
                   for v in array.flat):
            raise InputError(f"{subject} {holds} object values, not numbers")
        array = array.astype(float)
    if np.iscomplexobj(array):
        raise InputError(f"{subject} {holds} complex numbers; landing points are real")
    if array.dtype.kind not in "iuf":
        raise InputError(f"{subject} {holds} {array.dtype} values, not numbers")
    return np.asarray(array, dtype=float)


def _from_3xn(ri: np.ndarray, path: Path) -> np.ndarray:
    if ri.ndim != 2 or ri.shape[0] != 3:
        raise InputError(f"target: 'ri' in '{path}' must be 3 x N, got shape {ri.shape}")
    return np.ascontiguousarray(ri.T)


def _read_csv(path: Path) -> np.ndarray:
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"target: '{path}' is not UTF-8 text (byte 0x{raw[exc.start]:02x} "
                         f"at offset {exc.start})") from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(",")]
        try:
            values = [float(c) for c in cells]
        except ValueError:
            separator = _other_separator(line)
            if separator:  # numbers apart, but not by commas (numpy's savetxt: spaces)
                raise InputError(f"target: '{path}' line {number}: the values are separated "
                                 f"by {separator}; a CSV target separates x, y, z by "
                                 "commas") from None
            if not rows and number == _first_line(text) and not any(map(_is_finite, cells)):
                continue  # a header: no cell is a finite number (a column may be "nan")
            raise InputError(f"target: '{path}' line {number}: expected three numbers "
                             f"x, y, z, got '{line[:40]}'") from None
        if len(values) != 3:
            raise InputError(f"target: '{path}' line {number}: expected three numbers "
                             f"x, y, z, got {len(values)}")
        rows.append(values)
    if not rows:
        raise InputError(f"target: '{path}' holds no points (an empty CSV file)")
    return np.array(rows, dtype=float)


def _is_finite(cell: str) -> bool:
    return _is_number(cell) and math.isfinite(float(cell))


def _other_separator(line: str) -> str:
    """'semicolons', 'tabs', 'spaces' or 'spaces and tabs' where ``line`` (whose commas
    do not part it into numbers) is numbers apart by those, a separator at its end
    allowed; '' otherwise."""
    blank = "spaces and tabs" if "\t" in line else "spaces"
    for mark, name in ((";", "semicolons"), ("\t", "tabs"), (None, blank)):
        cells = [c.strip() for c in line.split(mark)]
        if cells and cells[-1] == "":
            cells.pop()
        if len(cells) > 1 and all(map(_is_number, cells)):
            return name
    return ""


def _is_number(cell: str) -> bool:
    """Whether ``float`` reads the cell ("nan" too)."""
    try:
        float(cell)
        return True
    except ValueError:
        return False


def _first_line(text: str) -> int:
    for number, line in enumerate(text.splitlines(), start=1):
        if line.strip() and not line.strip().startswith("#"):
            return number
    return 0


def read_target_meta(path: str | Path) -> dict[str, Any]:
    """What a target file records about how it was made (``{}`` if nothing).

    :func:`save_target` stores ``meta`` (a JSON text: the model, the scenario) in
    ``.npz`` and ``.mat`` files; CSV files carry none.
    """
    path = Path(path)
    try:
        if path.suffix.lower() == ".npz":
            with np.load(path) as data:
                text = str(data["meta"]) if "meta" in data else ""
        elif path.suffix.lower() == ".mat":
            data = scipy.io.loadmat(path)
            text = "".join(np.asarray(data.get("meta", [])).ravel().tolist())
        else:
            return {}
        meta = json.loads(text) if text else {}
    except Exception:  # no or unreadable meta: nothing is known
        return {}
    return meta if isinstance(meta, dict) else {}


def check_target_path(path: str | Path) -> None:
    """Refuse a target output path that cannot be written (before anything runs)."""
    path = Path(path)
    if path.name.lower() in (".mat", ".npz", ".csv"):  # Path reads '.mat' as a name alone
        raise InputError(f"--out: '{path}' has no name before its suffix; give one such as "
                         f"'{path.with_name('target' + path.name)}'")
    if path.suffix.lower() not in (".mat", ".npz", ".csv"):
        raise InputError(f"--out: '{path}' must end in .mat, .npz or .csv")
    if path.is_dir():
        raise InputError(f"--out: '{path}' is a folder; give a file name such as "
                         f"{path / ('target' + path.suffix)}")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise InputError(f"--out: '{path}' is below '{parent}', which is a file")


def save_target(points: np.ndarray, path: str | Path, meta: dict[str, Any] | None = None) -> None:
    """Write landing points (N, 3) m as a target: ``.mat`` (``ri``, 3 x N), ``.npz`` or ``.csv``.

    ``meta`` (JSON-ready: the model, the scenario) is stored as a JSON text variable
    ``meta`` in ``.mat`` and ``.npz`` files (:func:`read_target_meta` reads it back).
    """
    path = Path(path)
    check_target_path(path)
    suffix = path.suffix.lower()
    points = np.asarray(points, dtype=float)
    if not np.isfinite(points).all():
        raise InputError("target: the points hold non-finite values (inf or nan)")
    extra = {"meta": json.dumps(meta, allow_nan=False)} if meta else {}
    if suffix == ".mat":
        with atomic.atomic_path(path, suffix=".mat") as tmp:
            scipy.io.savemat(tmp, {"ri": points.T.copy(), **extra})
    elif suffix == ".npz":
        with atomic.atomic_path(path, suffix=".npz") as tmp:
            np.savez(tmp, ri=points.T.copy(), **extra)
    else:
        lines = ["x,y,z"] + [",".join(repr(float(v)) for v in p) for p in points]
        atomic.write_text(path, "\n".join(lines) + "\n")


def course_scenario() -> Scenario:
    """The ``assignment`` scenario with the design that made the course's Part 2 file."""
    return load_scenario("assignment").with_overrides(dict(COURSE_DESIGN))


def course_target() -> np.ndarray:
    """The course's Part 2 target, recomputed: landing points (3000, 3) m in release order.

    The free-fall model of :func:`course_scenario`; equal to the course's
    ``robotprint_data.mat`` (its ``ri`` transposed) to within 1e-13 m.
    """
    return freefall_landing(course_scenario())


# ---- exports --------------------------------------------------------------------------------
def status_legend() -> str:
    """``"0 landed; 1 not landed in time; ..."``: what each status code means."""
    return "; ".join(f"{code} {name}" for code, name in sorted(NAMES.items()))


def export_matlab(result: Result, path: str | Path) -> None:
    """Write a ``.mat`` for MATLAB users: ``ri`` (3 x N landing points, the course's
    layout), what ``result.npz`` holds (:meth:`robotprint.results.Result.saved_arrays`:
    N x 3 arrays as they are; a many-body run's deposits too), ``status_legend`` (what
    each status code means), ``units`` (a struct: the unit of each array) and
    ``scenario`` (the resolved scenario as TOML text)."""
    arrays: dict[str, Any] = {k: np.asarray(v) for k, v in result.saved_arrays().items()}
    arrays["ri"] = result.landing_position.T.copy()
    arrays["status"] = arrays["status"].astype(np.int32)
    arrays["status_legend"] = status_legend()
    arrays["units"] = {k: v for k, v in UNITS.items() if k in arrays}
    arrays["scenario"] = result.scenario.to_toml()
    arrays["scheme"] = result.scheme
    arrays["field_on"] = bool(result.field_on)
    with atomic.atomic_path(path, suffix=".mat") as tmp:
        scipy.io.savemat(tmp, arrays)


def _vtk_points(points: np.ndarray, data: dict[str, np.ndarray], title: str,
                lines: list[list[int]] | None = None, vertices: int | None = None) -> str:
    n = points.shape[0]
    vertices = n if vertices is None else vertices
    out = ["# vtk DataFile Version 3.0", title, "ASCII", "DATASET POLYDATA",
           f"POINTS {n} double"]
    out += [f"{p[0]:.9g} {p[1]:.9g} {p[2]:.9g}" for p in points]
    out.append(f"VERTICES {vertices} {2 * vertices}")
    out += [f"1 {i}" for i in range(vertices)]
    if lines:
        out.append(f"LINES {len(lines)} {sum(len(line) + 1 for line in lines)}")
        out += [" ".join(map(str, [len(line), *line])) for line in lines]
    if data and n:
        out.append(f"POINT_DATA {n}")
        for name, values in data.items():
            out += [f"SCALARS {name} double 1", "LOOKUP_TABLE default"]
            out += [f"{v:.9g}" for v in values]
    return "\n".join(out) + "\n"


def _icosphere() -> tuple[np.ndarray, np.ndarray]:
    """A unit sphere as 42 vertices and 80 triangles (an icosahedron refined once)."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    vertices = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    faces = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
             [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
             [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
             [8, 6, 7], [9, 8, 1]]
    points = [np.array(v, dtype=float) / np.linalg.norm(v) for v in vertices]
    middle: dict[tuple[int, int], int] = {}

    def mid(a: int, b: int) -> int:
        key = (min(a, b), max(a, b))
        if key not in middle:
            p = points[a] + points[b]
            points.append(p / np.linalg.norm(p))
            middle[key] = len(points) - 1
        return middle[key]

    refined = []
    for a, b, c in faces:
        ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
        refined += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
    return np.array(points), np.array(refined, dtype=np.int64)


def deposits_vtk(result: Result) -> str:
    """The printed structure for ParaView: every deposit as a sphere of radius R (80
    triangles) at its resting centre, with cell data height (m), layer, charge (C),
    temperature (K) at the end, landing time (s) and release index."""
    d = result.deposits
    landed = np.flatnonzero(d.landed)
    unit, faces = _icosphere()
    radius = d.radius
    count = landed.size
    out = ["# vtk DataFile Version 3.0",
           f"robotprint {result.scenario.name}: deposits as spheres of radius {radius:g} m",
           "ASCII", "DATASET POLYDATA", f"POINTS {count * len(unit)} double"]
    for i in landed:
        centre = d.position[i]
        out += [f"{p[0]:.9g} {p[1]:.9g} {p[2]:.9g}" for p in centre + radius * unit]
    out.append(f"POLYGONS {count * len(faces)} {4 * count * len(faces)}")
    for k in range(count):
        base = k * len(unit)
        out += [f"3 {a + base} {b + base} {c + base}" for a, b, c in faces]
    if count:
        out.append(f"CELL_DATA {count * len(faces)}")
        layer = d.layer
        for name, values in (("height", d.height), ("layer", layer.astype(float)),
                             ("charge", d.charge), ("temperature", d.temperature),
                             ("landing_time", result.landing_time),
                             ("droplet", np.arange(result.count, dtype=float))):
            out += [f"SCALARS {name} double 1", "LOOKUP_TABLE default"]
            for i in landed:
                out += [f"{values[i]:.9g}"] * len(faces)
    return "\n".join(out) + "\n"


def default_frames(end_time: float) -> int:
    """Frames of an animation or a VTK series: 25 per second of the run, 2 to 400."""
    return int(min(400, max(2, math.ceil(25 * end_time) + 1)))


def bed_vtk(scenario: Scenario) -> str:
    """The bed for ParaView: every pixel as a point with its charge (C) and whether it is
    on, and the bed's outline (a closed line in y = 0) as four more points."""
    pos, charge = scenario.pixel_positions(), scenario.pixel_charges()
    n = pos.shape[0]
    half = scenario.bed.size / 2
    corners = np.array([[-half, 0, -half], [half, 0, -half], [half, 0, half], [-half, 0, half]])
    points = np.vstack([pos, corners])
    return _vtk_points(
        points, {"charge": np.concatenate([charge, np.zeros(4)]),
                 "on": np.concatenate([(charge != 0).astype(float), np.zeros(4)])},
        f"robotprint {scenario.name}: bed pixels (charge, C) and outline",
        lines=[[n, n + 1, n + 2, n + 3, n]], vertices=n)


def export_vtk(result: Result, folder: str | Path, frames: int | None = None,
               progress: Any = None) -> list[Path]:
    """Write ParaView files: ``bed.vtk`` (the pixels with their charge, and the bed
    outline), ``landed.vtk`` (landing points with flight time, temperatures, release
    time), for a many-body run ``deposits.vtk`` (the printed structure as spheres,
    :func:`deposits_vtk`) and, when the result has trajectories, a time series ``droplets_NNNN.vtk``
    listed in ``droplets.vtk.series`` (open that in ParaView).

    Parameters
    ----------
    result : Result
    folder : path-like
    frames : int, optional
        Frames of the time series; default :func:`default_frames` of the run's length.
    progress : callable, optional
        Called with the number of frames written so far.

    Returns
    -------
    list of Path
        The files written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    bed_path = folder / "bed.vtk"
    atomic.write_text(bed_path, bed_vtk(result.scenario))
    written.append(bed_path)
    landed = result.landed
    landed_path = folder / "landed.vtk"
    atomic.write_text(landed_path, _vtk_points(
        result.landing_position[landed],
        {"flight_time": result.flight_time[landed],
         "landing_temperature": result.landing_temperature[landed],
         "final_temperature": result.final_temperature[landed],
         "release_time": result.release_time[landed]},
        f"robotprint {result.scenario.name}: landed droplets"))
    written.append(landed_path)
    if result.deposits is not None:
        spheres = folder / "deposits.vtk"
        atomic.write_text(spheres, deposits_vtk(result))
        written.append(spheres)
    if result.samples is not None:
        series = []
        count = default_frames(result.scenario.end_time()) if frames is None else frames
        times = np.linspace(0.0, result.scenario.end_time(), count)
        for j, (t, (_, theta)) in enumerate(zip(times, result.temperatures_along(times),
                                                strict=True)):
            present, pos = result.positions_at(float(t))
            keep = present & np.isfinite(pos).all(axis=1) & np.isfinite(theta)
            name = f"droplets_{j:04d}.vtk"
            atomic.write_text(folder / name, _vtk_points(
                pos[keep], {"temperature": theta[keep],
                            "release_time": result.release_time[keep]},
                f"robotprint {result.scenario.name}: t = {t:.6g} s"))
            series.append({"name": name, "time": float(t)})
            written.append(folder / name)
            if progress is not None:
                progress(j + 1)
        index = folder / "droplets.vtk.series"
        atomic.write_text(index, json.dumps({"file-series-version": "1.0", "files": series},
                                            indent=1))
        written.append(index)
    return written


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, so that ``json.dumps(...,
    allow_nan=False)`` writes valid JSON (NaN and Infinity are not JSON)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value

