"""The submodel registry: which laws can fill each slot of the model.

A *slot* is one part of the physics that a scenario chooses by name in its ``[physics]``
table (``gravity``, ``electric``, ``drag``, ``convection``, ...). A *submodel* fills a
slot: an option name, a **law** (a function compiled with ``numba.njit`` that acts on one
droplet) and a **pack** function that reads the law's parameters from a scenario. Each
built-in submodel registers itself, beside its law, in its own module
(:mod:`robotprint.physics.gravity`, :mod:`~robotprint.physics.drag`, ...); a user's
submodel registers the same way (:func:`register_force`, :func:`register_heat`) and, when a
scenario chooses it, is compiled into one right-hand side with the built-in ones
(:mod:`robotprint.integrate.compose`), so it runs with every scheme, executor and batch.

The two interfaces a law can have:

``force(x, y, z, vx, vy, vz, p) -> (ax, ay, az)``
    Acceleration (m/s^2) of a droplet at position (m) and velocity (m/s); ``p`` is a tuple
    of the ``size`` numbers the submodel's ``pack(scenario, droplet)`` returned.
``heat(theta, x, y, z, vx, vy, vz, dax, day, daz, p) -> dtheta/dt``
    Rate of change of the droplet's temperature (K/s) at temperature ``theta`` (K);
    ``(dax, day, daz)`` is the acceleration of the ``drag`` slot (m/s^2), so a law can
    turn the drag's work into heat; ``p`` holds what ``pack(scenario, droplet, phase)``
    returned for the phase, ``"flight"`` or ``"bed"`` (after landing the droplet rests on
    the bed: velocity and drag are zero there).

``p`` is a tuple of floats rather than an array so that a law costs no more than its
arithmetic: the compiled driver calls laws billions of times.

Slots are summed in the order they were registered; option code 0 is always ``"off"``.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import weakref
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numba

from robotprint._kernel_cache import source_digest
from robotprint.errors import InputError

Kind = Literal["force", "heat", "field", "system"]
Phase = Literal["flight", "bed"]

#: Number of arguments of each kind of law.
ARITY = {"force": 7, "heat": 11}


@dataclass(frozen=True)
class Submodel:
    """One option of a slot.

    Attributes
    ----------
    slot, name : str
        Where it goes and the name a scenario selects it by.
    kind : {"force", "heat", "field", "system"}
    law : numba dispatcher or None
        The compiled per-droplet law (see the module docstring); None for the bed's
        pixel field, which the driver sums itself, and for ``system`` options (laws
        between droplets, which the many-body driver applies:
        :mod:`robotprint.integrate.many`).
    pack : callable
        ``pack(scenario, droplet)`` (forces) or ``pack(scenario, droplet, phase)`` (heat)
        returning the law's parameters, a sequence of ``size`` floats; ``droplet`` is the
        :class:`robotprint.physics.materials.DropletProperties` of the scenario.
    size : int
        How many parameters ``pack`` returns (the length of the law's ``p``).
    description : str
    phases : tuple of str
        Heat laws: where they act, ``"flight"`` and/or ``"bed"``.
    parameters : mapping of str to float
        Names and defaults of the scenario's ``custom`` values this submodel reads.
    """

    slot: str
    name: str
    kind: Kind
    law: Any
    pack: Callable[..., Sequence[float]]
    size: int = 0
    description: str = ""
    phases: tuple[str, ...] = ("flight",)
    parameters: Mapping[str, float] = field(default_factory=dict)

    @property
    def builtin(self) -> bool:
        """Whether the package itself provides it."""
        return getattr(self.pack, "__module__", "").startswith("robotprint.")


@dataclass
class Slot:
    """A part of the model chosen by name: its kind, default and options (``off`` aside).

    A slot that cannot be off (``offable = False``, such as ``deposition``: a droplet
    comes to rest somehow) has only its options as choices; their codes still start at 1.
    """

    name: str
    kind: Kind
    description: str
    default: str = "off"
    options: dict[str, Submodel] = field(default_factory=dict)
    offable: bool = True

    def choices(self) -> list[str]:
        """Every name that can fill the slot, ``off`` first (when it can be off)."""
        return ["off", *self.options] if self.offable else list(self.options)

    def code(self, name: str) -> int:
        """The option's code for the compiled model: 0 for ``off``, then 1, 2, ..."""
        return 0 if name == "off" else 1 + list(self.options).index(name)


#: Every slot, in the order its terms are summed.
SLOTS: dict[str, Slot] = {}


def register_slot(name: str, kind: Kind, description: str, default: str = "off",
                  offable: bool = True) -> Slot:
    """Declare a slot (once); later calls return the existing one unchanged."""
    if name not in SLOTS:
        if not name.isidentifier():
            raise InputError(f"slot '{name}': a slot name must be a Python identifier")
        SLOTS[name] = Slot(name, kind, description, default, offable=offable)
    slot = SLOTS[name]
    if slot.kind != kind:
        raise InputError(f"slot '{name}': holds {slot.kind} laws, not {kind} laws")
    return slot


def _arity(law: Any, what: str) -> int:
    # with NUMBA_DISABLE_JIT=1 (the pure-Python path, for debugging) njit returns the function
    py_func = getattr(law, "py_func", law if numba.config.DISABLE_JIT else None)
    if py_func is None or not callable(law):
        raise InputError(f"{what}: the law must be a function compiled with numba.njit")
    return len(inspect.signature(py_func).parameters)


def _check_law(law: Any, kind: str, what: str) -> None:
    count = _arity(law, what)
    if count != ARITY[kind]:
        expected = ("(x, y, z, vx, vy, vz, p)" if kind == "force"
                    else "(theta, x, y, z, vx, vy, vz, dax, day, daz, p)")
        raise InputError(f"{what}: a {kind} law takes {ARITY[kind]} arguments {expected}, "
                         f"this one takes {count}")


def _add(submodel: Submodel, replace: bool) -> Submodel:
    slot = SLOTS[submodel.slot]
    what = f"physics.{submodel.slot} = '{submodel.name}'"
    if submodel.name == "off":
        raise InputError(f"{what}: 'off' is reserved")
    if submodel.name in slot.options and not replace:
        raise InputError(f"{what}: already registered (pass replace=True to replace it)")
    for key, value in submodel.parameters.items():
        if not key.replace("_", "").replace(".", "").isalnum():
            raise InputError(f"{what}: parameter name '{key}' must be letters, digits, _ or .")
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise InputError(f"{what}: the default of parameter '{key}' must be a number")
    slot.options[submodel.name] = submodel
    return submodel


def register(
    slot: str,
    name: str,
    law: Any,
    pack: Callable[..., Sequence[float]],
    size: int,
    *,
    phases: Sequence[str] = ("flight",),
    description: str = "",
    parameters: Mapping[str, float] | None = None,
    replace: bool = False,
) -> Submodel:
    """Register a force law or a heat term under ``physics.<slot> = "<name>"``.

    The law's arguments tell which it is (the module docstring gives both interfaces).

    Parameters
    ----------
    slot : str
        A built-in slot (``gravity``, ``drag``, ``convection``, ...) to add an option to,
        or a new name, which makes a new slot (default ``off``).
    name : str
        The option name a scenario selects.
    law : numba dispatcher
        A force ``law(x, y, z, vx, vy, vz, p) -> (ax, ay, az)`` (m, m/s -> m/s^2), or a
        heat term ``law(theta, x, y, z, vx, vy, vz, dax, day, daz, p) -> dtheta/dt``
        (K/s), on one droplet; ``p`` is a tuple of the floats that ``pack`` returned.
    pack : callable
        ``pack(scenario, droplet) -> sequence of size floats`` for a force,
        ``pack(scenario, droplet, phase)`` for a heat term, called once per scenario;
        ``droplet`` holds the droplet's mass (kg), charge (C), radius (m), thermal mass
        (J/K), ... (:class:`robotprint.physics.materials.DropletProperties`).
    size : int
        The number of parameters ``pack`` returns.
    phases : sequence of {"flight", "bed"}
        Heat terms: where they act, in flight and/or on the bed after landing.
    description : str
        One line for ``docs`` and error messages.
    parameters : mapping of str to float, optional
        Values of the scenario's ``[custom]`` table this submodel reads, with defaults;
        a scenario that selects it gets the defaults it does not set, and
        ``custom.<key>`` can then be overridden and designed like any other field.
    replace : bool
        Replace an option of the same name.

    Returns
    -------
    Submodel
    """
    what = f"physics.{slot} = '{name}'"
    kind = "heat" if _arity(law, what) == ARITY["heat"] else "force"
    _check_law(law, kind, what)
    phases = tuple(phases) if kind == "heat" else ("flight",)
    if not phases or not set(phases) <= {"flight", "bed"}:
        raise InputError(f"{what}: phases must be 'flight' and/or 'bed'")
    created = slot not in SLOTS
    register_slot(slot, kind, f"user {kind} slot '{slot}'")
    try:
        return _add(Submodel(slot, name, kind, law, pack, _size(size, slot, name), description,
                             phases, dict(parameters or {})), replace)
    except InputError:
        if created:  # a refused registration leaves no empty slot behind
            del SLOTS[slot]
        raise


def register_force(slot: str, name: str, acceleration: Any,
                   pack: Callable[[Any, Any], Sequence[float]], size: int,
                   **options: Any) -> Submodel:
    """Register a force law (:func:`register` with an ``acceleration`` law)."""
    _check_law(acceleration, "force", f"physics.{slot} = '{name}'")
    return register(slot, name, acceleration, pack, size, **options)


def register_heat(slot: str, name: str, rate: Any,
                  pack: Callable[[Any, Any, str], Sequence[float]], size: int,
                  phases: Sequence[str] = ("flight",), **options: Any) -> Submodel:
    """Register a heat term (:func:`register` with a ``rate`` law acting in ``phases``)."""
    _check_law(rate, "heat", f"physics.{slot} = '{name}'")
    return register(slot, name, rate, pack, size, phases=phases, **options)


def register_field(slot: str, name: str, pack: Callable[..., Any], description: str) -> Submodel:
    """Register the bed's pixel field (summed by the driver, not a per-droplet law)."""
    return _add(Submodel(slot, name, "field", None, pack, 0, description), False)


def register_system(slot: str, name: str, description: str) -> Submodel:
    """Register an option of a ``system`` slot: physics between droplets (pair forces,
    deposition), applied by the many-body driver rather than composed per droplet."""
    return _add(Submodel(slot, name, "system", None, _no_parameters, 0, description, ()),
                False)


def _no_parameters(*_: Any) -> list[float]:
    return []


def _size(size: Any, slot: str, name: str) -> int:
    if isinstance(size, bool) or not isinstance(size, int) or not 0 <= size <= 64:
        raise InputError(f"physics.{slot} = '{name}': size must be the number of parameters "
                         f"pack returns, 0 to 64 (got {size!r})")
    return size


def unregister(slot: str, name: str) -> None:
    """Remove a registered option (a slot a user made disappears with its last option)."""
    options = SLOTS[slot].options
    options.pop(name, None)
    if not options and SLOTS[slot].description.startswith("user "):
        del SLOTS[slot]


def choices(slot: str) -> list[str]:
    """Every name that can fill ``slot``, ``off`` first."""
    return SLOTS[slot].choices()


def submodel(slot: str, name: str) -> Submodel | None:
    """The registered option ``name`` of ``slot`` (None for ``off``)."""
    return None if name == "off" else SLOTS[slot].options[name]


def resolve(choice: Mapping[str, Any]) -> dict[str, str]:
    """Every slot's option for a ``[physics]`` table: given ones checked, others default.

    Raises
    ------
    ValueError
        An unknown slot or option (reported as a field error by the scenario).
    """
    unknown = [k for k in choice if k not in SLOTS]
    if unknown:
        raise ValueError(f"physics.{unknown[0]}: unknown slot (slots: {', '.join(SLOTS)})")
    out = {}
    for name, slot in SLOTS.items():
        value = choice.get(name, slot.default)
        if not isinstance(value, str) or value not in slot.choices():
            raise ValueError(f"physics.{name}: '{value}' is not one of "
                             f"{' | '.join(slot.choices())}")
        out[name] = value
    return out


# ---- compositions ------------------------------------------------------------------------------
@dataclass(frozen=True)
class SlotLaws:
    """One slot of a composition: its name, kind, options (codes 1, 2, ... in order) and
    the codes of those whose laws are compiled into its kernels.

    An option that is registered but not compiled keeps its code; a model that chooses it
    cannot be made with this composition (:meth:`Composition.check`).
    """

    name: str
    kind: Kind
    options: tuple[Submodel, ...]
    compiled: frozenset[int]

    def code(self, option: str) -> int:
        """The option's code: 0 for ``off``, else its place among the options plus one."""
        if option == "off":
            return 0
        return 1 + [s.name for s in self.options].index(option)


class Composition:
    """A snapshot of the registry: every slot with its options, in order, and which of
    their laws are compiled.

    The compiled kernels are made per composition
    (:mod:`robotprint.integrate.compose`); ``digest`` names it, from the package's
    sources and every law's code.

    Parameters
    ----------
    slots : tuple of SlotLaws
        In summation order; :func:`composition` takes them from the registry.
    """

    def __init__(self, slots: tuple[SlotLaws, ...]) -> None:
        self.slots = slots
        self.names = tuple(s.name for s in slots)
        self.digest = _digest(slots)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Composition) and other.digest == self.digest

    def __hash__(self) -> int:
        return hash(self.digest)

    def __getstate__(self) -> dict[str, Any]:
        return {"slots": self.slots}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # a worker process gets the submodels it needs with the problem it evaluates
        for slot in state["slots"]:
            if slot.name not in SLOTS:
                register_slot(slot.name, slot.kind, f"user {slot.kind} slot '{slot.name}'")
            for sub in slot.options:
                SLOTS[slot.name].options.setdefault(sub.name, sub)
        self.__init__(state["slots"])

    def slot(self, name: str) -> SlotLaws:
        """The slot called ``name``."""
        return self.slots[self.names.index(name)]

    def check(self, codes: Sequence[int]) -> None:
        """Raise ValueError unless ``codes`` (one per slot) choose compiled options only."""
        if len(codes) != len(self.slots):
            raise ValueError(f"codes: {len(codes)} given, the composition has "
                             f"{len(self.slots)} slots")
        for slot, code in zip(self.slots, codes, strict=True):
            if code != 0 and code not in slot.compiled:
                option = (slot.options[code - 1].name if 0 < code <= len(slot.options)
                          else f"code {code}")
                raise ValueError(f"physics.{slot.name}: '{option}' is not compiled into "
                                 "this composition (make it with composition() of the "
                                 "[physics] tables that choose it)")


def composition(chosen: Iterable[Mapping[str, str]] | None = None) -> Composition:
    """The composition of the registry as it is now.

    Parameters
    ----------
    chosen : iterable of mappings of slot name to option name, optional
        The ``[physics]`` tables of the scenarios the kernels are for. While each of them
        keeps every slot to its default option or off, only the defaults' laws are
        compiled (with any option sharing one: ``chow-seed-typo`` shares ``chow``'s), so
        that the common first run compiles no law it cannot use; a scenario choosing
        any other option gets every registered law, so that trying options costs one
        more compilation, not one per combination. A design, which packs the heat terms
        off, shares its printer's composition either way. Default: every registered law.
    """
    tables = None if chosen is None else list(chosen)
    pruned = {name: _compiled(slot, True) for name, slot in SLOTS.items()}
    # by name, so that an option no longer registered reaches pack's error, not a lookup's
    kept = {name: {"off"} | {option for j, option in enumerate(slot.options)
                             if j + 1 in pruned[name]} for name, slot in SLOTS.items()}
    defaults = tables is not None and all(
        t.get(name, slot.default) in kept[name] for t in tables for name, slot in SLOTS.items())
    slots = tuple(SlotLaws(s.name, s.kind, tuple(s.options.values()),
                           pruned[name] if defaults else _compiled(s, False))
                  for name, s in SLOTS.items())
    for known in _RECENT:  # every run asks: the digest is kept
        if known.slots == slots:
            return known
    _RECENT.insert(0, Composition(slots))
    del _RECENT[8:]
    return _RECENT[0]


#: The compositions made last, newest first.
_RECENT: list[Composition] = []


def _compiled(slot: Slot, defaults: bool) -> frozenset[int]:
    """The codes of ``slot``'s options compiled: all, or (``defaults``) those of options
    sharing the default's law and those without a law (the bed's field, the system
    slots: they cost nothing to compile)."""
    options = list(slot.options.values())
    if not defaults:
        return frozenset(range(1, len(options) + 1))
    default = slot.options.get(slot.default)
    law = None if default is None else id(default.law)
    return frozenset(j + 1 for j, sub in enumerate(options)
                     if sub.law is None or id(sub.law) == law)


def qualified_name(law: Any) -> str:
    """``module.function`` of a law."""
    py_func = getattr(law, "py_func", law)
    return f"{py_func.__module__}.{py_func.__qualname__}"


def _code_digest(law: Any) -> str:
    """A digest of a law's code: its source where it has one, and its code objects.

    Computed once per law object (reading the source costs about a millisecond, and every
    run composes its model).
    """
    known = _CODE_DIGESTS.get(law)
    if known is None:
        known = _CODE_DIGESTS[law] = _code_digest_of(law)
    return known


#: Digests of the laws seen so far, by the law object.
_CODE_DIGESTS: weakref.WeakKeyDictionary[Any, str] = weakref.WeakKeyDictionary()


def _code_digest_of(law: Any) -> str:
    py_func = getattr(law, "py_func", law)
    digest = hashlib.sha256(qualified_name(law).encode())
    with contextlib.suppress(OSError, TypeError):
        digest.update(inspect.getsource(py_func).encode())

    def walk(code: Any) -> None:
        digest.update(code.co_code)
        digest.update(repr(code.co_names).encode())
        for const in code.co_consts:
            if hasattr(const, "co_code"):
                walk(const)
            else:
                digest.update(repr(const).encode())

    walk(py_func.__code__)
    return digest.hexdigest()


def _digest(slots: tuple[SlotLaws, ...]) -> str:
    # what the composed source depends on: the slots' places and the compiled options
    # (registering an option that no scenario chooses leaves it alone)
    digest = hashlib.sha256(source_digest().encode())
    digest.update(numba.__version__.encode())
    for i, slot in enumerate(slots):
        digest.update(f"{i}:{slot.name}:{slot.kind}".encode())
        for code in sorted(slot.compiled):
            sub = slot.options[code - 1]
            digest.update(f"{code}:{sub.name}:{sub.phases}:{sub.size}".encode())
            if sub.law is not None:
                digest.update(_code_digest(sub.law).encode())
    return digest.hexdigest()


def declared_parameters(choice: Mapping[str, Any]) -> dict[str, float]:
    """The ``custom`` parameters (name -> default) read by the options a table selects."""
    out: dict[str, float] = {}
    for slot, option in resolve(choice).items():
        if option != "off":
            out.update(SLOTS[slot].options[option].parameters)
    return out
