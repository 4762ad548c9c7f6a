"""Compile a composition of laws together with the driver that steps them through time.

From a :class:`robotprint.physics.registry.Composition` (every slot with the laws of its
options, and which of them are compiled) this module writes the right-hand side of a
droplet's equations,

``flight_rates(count, todo, state, first, groups, ex, ey, ez, codes, table, offsets,
field_factor, k, stage)``
    d(state)/dt of the droplets ``state[todo[:count]]`` in flight, given the pixel field
    at each, into ``k[row, stage]``: the force laws of the chosen options summed in slot
    order, then the heat laws, each law given its parameters
    ``table[group, offsets[slot]:]`` as a tuple;
``bed_rates(count, todo, state, position, groups, codes, table, offsets, k, stage)``
    dtheta/dt of droplets resting on the bed,

as plain Python source, each slot a branch on the option code the scenario chose
(``model.codes``) over the options the composition compiles. That source takes the place
of the marked block at the top of :mod:`robotprint.integrate.driver`, and the whole is
written to a file in the cache folder (:func:`cache_folder`) and imported with the laws
bound to the names it calls. Numba then compiles laws, right-hand side and time stepping
together (the laws inline) and caches the result on disk beside that file: the first run
of a composition compiles, later runs load. The file's name carries a digest of the
package's sources and of every law's code, so a changed law gets a new file.

A scenario that keeps to each slot's default option (or off) has a composition of the
defaults' laws only; any other choice, one of every registered law
(:func:`robotprint.physics.registry.composition`).
"""

from __future__ import annotations

import contextlib
import importlib.util
import inspect
import os
import re
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

import numba

from robotprint import atomic
from robotprint._kernel_cache import source_digest
from robotprint.errors import InputError
from robotprint.physics.registry import Composition, SlotLaws, Submodel, qualified_name

_HERE = Path(__file__).resolve().parent
_BEGIN = "# >>> composed model"
_END = "# <<< composed model"
_LOADED: dict[tuple[str, str, str], ModuleType] = {}


def kernels(composition: Composition, template: str = "driver",
            field: str = "direct") -> ModuleType:
    """The compiled module of a composition (loaded once per process, compiled once per
    machine).

    Parameters
    ----------
    composition : Composition
    template : str
        A module of :mod:`robotprint.integrate` holding the marked block that the
        composed right-hand side replaces: ``driver`` (``run_blocks``,
        ``bed_temperatures``, ``rates_many``, ...).
    field : {"direct", "single", "tables"}
        The bed's field summed directly in float64 or in float32, or looked up in the fast
        solver's tables (:func:`robotprint.physics.coulomb.field_kind` of the model's
        arrays and precision): each is compiled only where it is used.
    """
    key = (composition.digest, template, field)
    module = _LOADED.get(key)
    if module is None:
        refuse_laws_that_do_not_compile(composition, template)
        module = _LOADED[key] = _load(composition, template, field)
    return module


#: The numbers a template calls the laws with: floats, and in the tangent driver complex
#: numbers too, for the complex-step derivatives of the laws in flight.
LAW_NUMBERS = {"sensitivity_driver": ("float64", "complex128")}
_COMPILES: dict[tuple[int, int, str], tuple[object, str]] = {}


def refuse_laws_that_do_not_compile(composition: Composition, template: str = "driver") -> None:
    """Raise InputError naming the first user's law of the composition that does not
    compile for the arguments ``template`` calls it with.

    Numba would otherwise stop the composed kernel's compilation with a traceback through
    the generated source. A user's law is compiled alone here, once per process, for
    floats and, where ``template`` needs it, complex numbers (its arguments and its
    parameters ``p``, a tuple); the package's own laws are left alone (they are tested).
    """
    for slot in composition.slots:
        for _, sub, _ in _acting(slot, None):
            if sub.builtin or not hasattr(sub.law, "py_func"):
                continue
            numbers = LAW_NUMBERS.get(template, ("float64",))
            if "flight" not in sub.phases:
                numbers = ("float64",)
            for number in numbers:
                reason = _compile_alone(sub, number)
                if reason and number == "float64":
                    raise InputError(f"physics.{sub.slot} = '{sub.name}': the law does not "
                                     f"compile for float64 arguments; Numba: {reason}")
                if reason:
                    raise InputError(f"physics.{sub.slot} = '{sub.name}': derivatives call "
                                     "the law with complex128 states and parameters, and it "
                                     "does not compile for them (compare real parts, "
                                     f"y.real < p[0].real, or unregister it); Numba: {reason}")


def _compile_alone(sub: Submodel, number: str) -> str:
    """'' if ``sub.law`` compiles for arguments of type ``number``, else Numba's reason
    in one line."""
    key = (id(sub.law), sub.size, number)  # the entry holds the law: the id stays its own
    known = _COMPILES.get(key)
    if known is None:
        kind = getattr(numba.types, number)
        count = len(inspect.signature(sub.law.py_func).parameters)
        p = numba.types.UniTuple(kind, sub.size) if sub.size else numba.types.Tuple(())
        options = {k: v for k, v in sub.law.targetoptions.items() if k != "nopython"}
        try:
            numba.njit(**options)(sub.law.py_func).compile((kind,) * (count - 1) + (p,))
            known = (sub.law, "")
        except numba.core.errors.NumbaError as error:  # typing, an unsupported construct
            known = (sub.law, _first_reason(str(error)))
        _COMPILES[key] = known
    return known[1]


def _first_reason(message: str) -> str:
    """The first line of a Numba error that says what failed."""
    lines = [line.strip() for line in re.sub(r"\x1b\[[0-9;]*m", "", message).splitlines()]
    lines = [line for line in lines if line and not line.startswith("Failed in ")]
    if not lines:
        return "a typing error"
    first = lines[0]
    if first.endswith(":") and len(lines) > 1:
        first = f"{first} {lines[1]}"
    return first


def source(composition: Composition, template: str = "driver", field: str = "direct") -> str:
    """The whole module compiled for a composition and a template, as Python source."""
    driver = (_HERE / f"{template}.py").read_text(encoding="utf-8")
    head, rest = driver.split(_BEGIN, 1)
    _, tail = rest.split(_END, 1)
    tail = tail.split("\n", 1)[1]
    if field not in _FIELD_FUNCTIONS:
        raise ValueError(f"field: '{field}' is not {' | '.join(_FIELD_FUNCTIONS)}")
    if field != "direct":
        direct = "from robotprint.physics.coulomb import bed_field,"
        if head.count(direct) != 1:
            raise ValueError(f"template {template}: imports bed_field otherwise than as "
                             f"'{direct}'")
        head = head.replace(direct, "from robotprint.physics.coulomb import "
                            f"{_FIELD_FUNCTIONS[field]} as bed_field,")
    return head + _composed_block(composition) + tail


#: The function of :mod:`robotprint.physics.coulomb` a template's ``bed_field`` names.
_FIELD_FUNCTIONS = {"direct": "bed_field", "single": "bed_field_single",
                    "tables": "bed_field_tables"}


# ---- source -----------------------------------------------------------------------------------
def _law_name(slot_index: int, option_index: int) -> str:
    return f"law_{slot_index}_{option_index + 1}"


def _composed_block(composition: Composition) -> str:
    lines = [_BEGIN + f": {composition.digest[:16]}, written by robotprint.integrate.compose",
             "import numpy as np", "", "from robotprint.jit import compiled_only", "",
             "# The laws called below, by slot and option:"]
    for i, slot in enumerate(composition.slots):
        for j, sub, codes in _acting(slot, None):
            names = " | ".join(f"'{slot.options[code - 1].name}'" for code in codes)
            lines.append(f"#   {_law_name(i, j)}: physics.{slot.name} = {names} "
                         f"({qualified_name(sub.law)})")
    lines += _loop(composition, "flight",
                   "flight_rates(count, todo, state, first, groups, ex, ey, ez, codes, table, "
                   "offsets, field_factor, k, stage)",
                   ["group = groups[first + np.int64(row)]",
                    "x, y, z = state[row, 0], state[row, 1], state[row, 2]",
                    "vx, vy, vz = state[row, 3], state[row, 4], state[row, 5]",
                    "theta = state[row, 6]",
                    "ax = ay = az = 0.0", "dax = day = daz = 0.0"])
    heat: list[tuple[int, SlotLaws]] = []
    for i, slot in enumerate(composition.slots):
        if slot.kind == "field":
            lines += [f"        if code_{i} != 0:  # {slot.name}",
                      "            f = field_factor[group]",
                      "            ax += f * ex[c]", "            ay += f * ey[c]",
                      "            az += f * ez[c]"]
        elif slot.kind == "system":
            continue  # between droplets: the many-body driver applies it
        elif slot.kind == "force" and _acting(slot, None):
            drag = slot.name == "drag"
            target = "dax, day, daz" if drag else "fx, fy, fz"
            lines += _dispatch(i, slot, None, target, "x, y, z, vx, vy, vz")
            names = ("dax", "day", "daz") if drag else ("fx", "fy", "fz")
            lines += [f"            {a} += {b}" for a, b in zip(("ax", "ay", "az"), names,
                                                                 strict=True)]
        elif slot.kind == "heat":
            heat.append((i, slot))
    lines.append("        heat = 0.0")
    args = "theta, x, y, z, vx, vy, vz, dax, day, daz"
    for i, slot in heat:
        if _acting(slot, "flight"):
            lines += _dispatch(i, slot, "flight", "rate", args)
            lines.append("            heat += rate")
    lines += [f"        k[row, stage, {j}] = {v}" for j, v in enumerate(
        ("vx", "vy", "vz", "ax", "ay", "az", "heat"))]
    lines += _loop(composition, "bed",
                   "bed_rates(count, todo, state, position, groups, codes, table, offsets, k, "
                   "stage)",
                   ["group = groups[row]", "theta = state[row, 0]",
                    "x, y, z = position[row, 0], position[row, 1], position[row, 2]",
                    "heat = 0.0"])
    for i, slot in heat:
        if _acting(slot, "bed"):
            lines += _dispatch(i, slot, "bed", "rate",
                               "theta, x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0")
            lines.append("            heat += rate")
    lines += ["        k[row, stage, 0] = heat", "", ""]
    return "\n".join(lines)


def _loop(composition: Composition, phase: str, signature: str, body: list[str]) -> list[str]:
    """A compiled function's head and the start of its loop over the rows ``todo[:count]``.

    Each slot's code and column offset is read once, before the loop (the compiler cannot
    tell that writing the derivatives leaves them alone), and the chosen laws' parameters
    (``p_<slot>_<option>``, tuples) once per run of rows of the same group: ``body`` must
    begin by setting ``group``.
    """
    lines = ["", "", "@compiled_only", f"def {signature}:"]
    reload = ["if group != current:", "    current = group"]
    for i, slot in enumerate(composition.slots):
        if (phase == "bed" and slot.kind != "heat") or slot.kind == "system" or (
                slot.kind != "field" and not _acting(slot, phase)):
            continue
        lines.append(f"    code_{i} = codes[{i}]")
        if slot.kind == "field":
            continue
        lines.append(f"    o_{i} = offsets[{i}]")
        for j, sub, codes in _acting(slot, phase):
            name = _parameters_name(i, j)
            zeros = ", ".join(["0.0"] * sub.size)
            lines.append(f"    {name} = ({zeros},)" if sub.size == 1
                         else f"    {name} = ({zeros})")
            values = ", ".join(f"table[group, o_{i} + {m}]" for m in range(sub.size))
            reload += [f"    if {_chosen(i, codes)}:",
                       f"        {name} = ({values},)" if sub.size == 1
                       else f"        {name} = ({values})"]
    lines += ["    current = -1", "    for c in range(count):", "        row = todo[c]"]
    return lines + [f"        {line}" for line in body[:1] + reload + body[1:]]


def _acting(slot: SlotLaws, phase: str | None) -> list[tuple[int, Submodel, list[int]]]:
    """The compiled laws of a slot's options that act in ``phase`` (all of a force
    slot's; every phase for None), each once: (index of its first option, that option,
    the codes of every option it serves).

    Options that share a law and its number of parameters (``chow`` and
    ``chow-seed-typo``, which differ only in a parameter) share one call, so the law is
    compiled into the right-hand side once.
    """
    laws: dict[tuple[int, int], tuple[int, Submodel, list[int]]] = {}
    for j, sub in enumerate(slot.options):
        if sub.law is None or j + 1 not in slot.compiled or (
                slot.kind == "heat" and phase is not None and phase not in sub.phases):
            continue
        key = (id(sub.law), sub.size)
        if key in laws:
            laws[key][2].append(j + 1)
        else:
            laws[key] = (j, sub, [j + 1])
    return list(laws.values())


def _chosen(i: int, codes: list[int]) -> str:
    """The test that slot ``i``'s option code is one of ``codes``."""
    return " or ".join(f"code_{i} == {code}" for code in codes)


def _parameters_name(slot_index: int, option_index: int) -> str:
    return f"p_{slot_index}_{option_index + 1}"


def _dispatch(i: int, slot: SlotLaws, phase: str | None, target: str, args: str) -> list[str]:
    """Branches calling the law of the chosen option with its parameters as a tuple.

    Options that do not act in ``phase`` (and codes that match no option, which packing
    rules out) give zeros.
    """
    lines = [f"        if code_{i} != 0:  # {slot.name}"]
    keyword = "if"
    for j, _, codes in _acting(slot, phase or "flight"):
        names = ", ".join(slot.options[code - 1].name for code in codes)
        lines += [f"            {keyword} {_chosen(i, codes)}:  # {names}",
                  f"                {target} = {_law_name(i, j)}({args}, "
                  f"{_parameters_name(i, j)})"]
        keyword = "elif"
    zeros = ", ".join(["0.0"] * len(target.split(",")))
    lines += ["            else:", f"                {target} = {zeros}"]
    return lines


def cache_folder() -> Path:
    """Where composed modules and their compiled code live.

    The folder ``kernels`` of ``$ROBOTPRINT_CACHE_DIR`` if set, else of
    ``$XDG_CACHE_HOME/robotprint`` or ``~/.cache/robotprint``, or of ``robotprint-<uid>``
    in the temporary directory if none of those can be written.
    """
    candidates = []
    if os.environ.get("ROBOTPRINT_CACHE_DIR"):
        candidates.append(Path(os.environ["ROBOTPRINT_CACHE_DIR"]))
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    user = os.getuid() if hasattr(os, "getuid") else "user"
    candidates += [Path(base) / "robotprint", Path(tempfile.gettempdir()) / f"robotprint-{user}"]
    for folder in candidates:
        with contextlib.suppress(OSError):
            (folder / "kernels").mkdir(parents=True, exist_ok=True)
            if os.access(folder / "kernels", os.W_OK):
                return folder / "kernels"
    raise OSError("robotprint: no writable cache folder (set ROBOTPRINT_CACHE_DIR)")


def _load(composition: Composition, template: str, field: str) -> ModuleType:
    package = source_digest()[:10]
    name = f"robotprint_model_{package}_{composition.digest[:16]}_{template}"
    if field != "direct":
        name += f"_{field}"
    folder = cache_folder()
    path = folder / f"{name}.py"
    text = source(composition, template, field)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        atomic.write_text(path, text)
        _prune(folder, package)
    else:
        with contextlib.suppress(OSError):
            os.utime(path)  # in use: not stale
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    for i, slot in enumerate(composition.slots):
        for j, sub, _ in _acting(slot, None):
            module.__dict__[_law_name(i, j)] = _inlined(sub.law)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _inlined(law):
    """The law compiled to be inlined where the right-hand side calls it."""
    if not hasattr(law, "py_func"):  # NUMBA_DISABLE_JIT: plain Python
        return law
    options = {k: v for k, v in law.targetoptions.items() if k != "nopython"}
    return numba.njit(**{**options, "inline": "always"})(law.py_func)


#: Composed modules of other versions of the package unused this long are removed, s.
STALE = 7 * 24 * 3600.0


def _prune(folder: Path, package: str) -> None:
    """Remove composed modules (and their compiled code) of other versions of the package
    that have not been used for :data:`STALE` seconds (two installed versions can share
    the folder without recompiling each other's)."""
    now = time.time()
    for old in folder.glob("robotprint_model_*.py"):
        recent = False
        with contextlib.suppress(OSError):
            recent = now - max(old.stat().st_mtime, old.stat().st_atime) < STALE
        if not old.name.startswith(f"robotprint_model_{package}_") and not recent:
            with contextlib.suppress(OSError):
                old.unlink()
            for cached in (folder / "__pycache__").glob(f"{old.stem}.*"):
                with contextlib.suppress(OSError):
                    cached.unlink()
