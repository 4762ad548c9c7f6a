"""Output folders that hold one run: a manifest of its files and a lock while it writes.

A command that writes into ``--out`` (``simulate``, ``optimize``, ``tolerance``,
``reproduce``) first checks the folder, without writing anything:

- a new or empty folder is taken;
- a folder that holds an earlier run's files (its ``manifest.json`` lists them) is
  refused, unless ``--force`` (the earlier run's files are removed first, so the two
  runs never mix) or, for ``optimize``, ``--resume`` of the same design, target, seed
  and optimizer;
- a non-empty folder without a manifest is refused (robotprint does not know its files
  and removes nothing it did not write);
- a folder another run is writing into (its lock is held by a live process) is refused.

While a run writes, ``.robotprint.lock`` (created atomically with ``O_EXCL``, holding the
process id) keeps a second run out; a lock left by a process that no longer exists is
taken over. ``manifest.json`` is written when the run starts (status ``running``) and
again when it ends (``complete``, ``interrupted`` or ``failed``) with the list of files
that belong to the run.

:func:`robotprint.optimize` keeps its ``out`` folder by the same rules (``force=True``,
``resume=True``), so a folder written from Python can be continued from the command line
and the other way round; its messages name its arguments rather than the flags
(:data:`API`).
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

from robotprint import atomic
from robotprint.errors import InputError

MANIFEST = "manifest.json"
LOCK = ".robotprint.lock"


class Words(NamedTuple):
    """How messages name the folder (``out``), its replacement (``force``), its
    continuation (``resume``) and the executor (``executor``, ``scheduler``: the Dask
    scheduler's address); ``on`` follows a name to say it is given (``=True``, empty on
    the command line)."""

    out: str
    force: str
    resume: str
    on: str
    executor: str
    scheduler: str

    def given(self, name: str) -> str:
        """The flag or argument ``name`` (``"force"``, ``"resume"``) as given:
        ``--resume`` or ``resume=True``."""
        return f"{getattr(self, name)}{self.on}"

    def set_to(self, name: str, value: str) -> str:
        """The flag or argument ``name`` given ``value``: ``--executor dask`` or
        ``executor='dask'``."""
        flag = getattr(self, name)
        return f"{flag}={value!r}" if self.on else f"{flag} {value}"


#: The command line's flags and the Python arguments of :func:`robotprint.optimize`.
CLI = Words("--out", "--force", "--resume", "", "--executor", "--dask-scheduler")
API = Words("out", "force", "resume", "=True", "executor", "scheduler")

#: The folders (resolved paths) whose lock a run of this process holds: a lock naming this
#: process is held if its folder is here, and left over from an ended run if not.
_HELD: set[str] = set()
_HELD_GUARD = threading.Lock()


def command_line() -> str:
    """The command as typed: ``robotprint`` and the arguments, shell-quoted."""
    return shlex.join(["robotprint", *sys.argv[1:]])


def check_folder_path(out: Path, words: Words = CLI) -> None:
    """Refuse an ``--out`` that exists and is not a folder, or lies below a file."""
    if out.exists() and not out.is_dir():
        raise InputError(f"{words.out}: '{out}' exists and is not a folder")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise InputError(f"{words.out}: '{out}' is below '{parent}', which is a "
                             "file, not a folder")


def _entries(folder: Path) -> list[str]:
    """Visible files below ``folder`` (relative POSIX paths), sorted; hidden entries
    (the lock, temporary files of atomic writes) are left out."""
    found = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        rel = Path(root).relative_to(folder)
        found += [(rel / f).as_posix() for f in files if not f.startswith(".")]
        if not files and not dirs and rel != Path("."):
            found.append(rel.as_posix() + "/")  # an empty folder is an entry too
    return sorted(found)


def _read_manifest(folder: Path, words: Words = CLI) -> dict[str, Any] | None:
    path = folder / MANIFEST
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError):
        raise InputError(f"{words.out}: '{path}' is unreadable; remove '{folder}' or "
                         "choose another folder") from None
    if not isinstance(data, dict) or not isinstance(data.get("files", []), list):
        raise InputError(f"{words.out}: '{path}' is not a robotprint manifest; choose "
                         "another folder")
    return data


def _lock_owner(folder: Path) -> dict[str, Any] | None:
    """The live holder of the folder's lock, or None (no lock, or a stale one); a run of
    this process (another thread's) holds it while its folder is in :data:`_HELD`."""
    path = folder / LOCK
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        pid, host = int(data["pid"]), str(data.get("host", ""))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError):
        # a lock being written this instant, or garbage: treat a young one as held
        try:
            young = time.time() - path.stat().st_mtime < 5
        except OSError:
            return None
        return {"pid": "?", "host": "", "command": "?"} if young else None
    if host and host != socket.gethostname():
        return data  # another machine's process: it cannot be checked, so it holds
    if pid == os.getpid():
        with _HELD_GUARD:
            return data if str(folder.resolve()) in _HELD else None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None  # stale: that process is gone
    except PermissionError:
        pass  # alive, someone else's
    return data


class OutputFolder:
    """The ``--out`` folder of one run (see the module docstring).

    Parameters
    ----------
    path : Path
        The folder.
    force : bool
        Replace an earlier run's files (``--force``).
    resume : bool
        Continue the earlier run in the folder (``--resume``); its manifest must carry
        the same ``identity``.
    identity : str, optional
        What makes two runs the same run (for ``optimize``: a hash of the design, the
        target, the seed and the optimizer).
    command : str, optional
        What the manifest and the lock record as the run's command (default: the
        command line, :func:`command_line`).
    words : Words, optional
        How messages name ``out``, ``force`` and ``resume``: :data:`CLI` or :data:`API`.
    adopt : tuple of str, optional
        The files this kind of run writes: with ``resume``, a folder without a manifest
        that holds only such files is taken as an earlier run of its kind that kept no
        manifest (as ``rp.optimize`` did before it kept one) and continued; whose run it
        is, the caller checks (for ``optimize``, the checkpoint's identity). ``force``
        never removes files that no manifest lists.
    outputs : tuple of str, optional
        The files this run writes: a folder in the place of one is refused before the
        run starts, not when it writes its results.
    """

    def __init__(self, path: Path, force: bool = False, resume: bool = False,
                 identity: str | None = None, command: str | None = None,
                 words: Words = CLI, adopt: tuple[str, ...] = (),
                 outputs: tuple[str, ...] = ()) -> None:
        self.words = words
        self.adopt = frozenset(adopt)
        self.outputs = tuple(outputs)
        if force and resume:
            raise InputError(f"{words.force}: give {words.given('force')} (start afresh) "
                             f"or {words.given('resume')} (continue), not both")
        self.path = Path(path)
        self.force, self.resume, self.identity = force, resume, identity
        self.command = command_line() if command is None else command
        self.made: list[Path] = []  # the folders acquire() made, the deepest first
        self.locked = False
        self.started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self.foreign: list[str] = []
        self.remove: list[str] = []

    # ---- before anything is written ---------------------------------------------------
    def check(self) -> None:
        """Refuse a folder this run may not write into; writes nothing.

        Raises
        ------
        InputError
            Not a folder, locked by a live run, holding files of another run (see
            the module docstring), or a folder where the run writes a file.
        """
        w = self.words
        check_folder_path(self.path, w)
        if not self.path.exists():
            if self.resume:
                raise InputError(f"{w.resume}: '{self.path}' does not exist; there "
                                 f"is nothing to continue (run without {w.given('resume')})")
            return
        owner = _lock_owner(self.path)
        if owner is not None:
            raise InputError(
                f"{w.out}: another robotprint run (process {owner.get('pid')}"
                f"{' on ' + owner['host'] if owner.get('host') else ''}) is writing into "
                f"'{self.path}'; wait for it to end or choose another folder (remove "
                f"'{self.path / LOCK}' only if no run is writing there)")
        self._plan()
        for name in self.outputs:  # last: the refusals above say what to do first
            if (self.path / name).exists() and not (self.path / name).is_file():
                raise InputError(f"{w.out}: '{self.path / name}' is a folder, where this run "
                                 f"writes a file; remove it or choose another {w.out}")

    def _plan(self) -> None:
        w = self.words
        entries = _entries(self.path)
        manifest = _read_manifest(self.path, w)
        if self.resume and manifest is None and entries and self.adopt.issuperset(entries):
            return  # an earlier run of this kind that kept no manifest: the caller checks whose
        if manifest is None:
            if entries:
                if self.resume:
                    raise InputError(f"{w.resume}: '{self.path}' holds no manifest.json of "
                                     "a robotprint run, so there is nothing to continue")
                shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
                raise InputError(
                    f"{w.out}: '{self.path}' is not empty ({shown}) and holds no "
                    "manifest.json of a robotprint run; choose a new or empty folder "
                    "(robotprint removes only files a run of its own recorded)")
            return
        earlier = (f"{manifest.get('command', 'an earlier run')} "
                   f"({manifest.get('status', '?')}, {manifest.get('started', '?')})")
        if self.resume:
            if self.identity is None or manifest.get("identity") != self.identity:
                raise InputError(f"{w.resume}: '{self.path}' holds another run "
                                 f"({earlier}); {w.given('resume')} continues only the same "
                                 "design, target, seed and optimizer")
            self.foreign = [e for e in manifest.get("foreign", []) if e in entries]
            return
        if not self.force:
            raise InputError(
                f"{w.out}: '{self.path}' holds the files of an earlier run: {earlier}; "
                f"give {w.given('force')} to replace them, or choose another folder")
        foreign = set(manifest.get("foreign", []))
        if manifest.get("status") == "complete":
            listed = {str(f) for f in manifest.get("files", [])} | {MANIFEST}
            self.remove = [e for e in entries if e in listed]
        else:  # the run could not list its files: all but what it called foreign
            self.remove = [e for e in entries if e not in foreign]
        self.foreign = [e for e in entries if e not in self.remove]

    # ---- the run ----------------------------------------------------------------------
    def acquire(self) -> None:
        """Create the folder, take its lock, remove what ``--force`` replaces and write
        the manifest (status ``running``).

        Raises
        ------
        InputError
            Another run holds the lock, or the folder changed since :meth:`check`.
        """
        self.made = [p for p in (self.path, *self.path.parents) if not p.exists()]
        self.path.mkdir(parents=True, exist_ok=True)
        self._lock()
        try:
            self.foreign, self.remove = [], []
            self._plan()  # again, under the lock: another run may have ended meanwhile
            earlier = (self.path / MANIFEST).is_file()  # a folder an earlier run wrote into
            self._remove_replaced()
            if earlier:
                self._remove_left_temporaries()
            self._write("running", [])
        except BaseException:
            self.release()
            raise

    def _lock(self) -> None:
        w = self.words
        path = self.path / LOCK
        text = json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                           "command": self.command, "started": self.started})
        for _ in range(2):
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                owner = _lock_owner(self.path)
                if owner is not None:
                    raise InputError(
                        f"{w.out}: another robotprint run (process {owner.get('pid')}) is "
                        f"writing into '{self.path}'; wait for it to end or choose another "
                        "folder") from None
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()  # stale: its process is gone; take it over
                continue
            with _HELD_GUARD:  # before the pid is in the file: never "ours but stale"
                _HELD.add(str(self.path.resolve()))
            self.locked = True
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as handle:
                    handle.write(text)
            except BaseException:
                self.release()
                raise
            return
        raise InputError(f"{w.out}: could not lock '{self.path}' (another run took it); "
                         "try again or choose another folder")

    def _remove_replaced(self) -> None:
        root = self.path.resolve()
        folders = set()
        for rel in self.remove:
            target = (self.path / rel).resolve()
            if root not in target.parents:
                continue  # never outside the folder
            if rel.endswith("/"):
                folders.add(target)
                continue
            with contextlib.suppress(FileNotFoundError):
                target.unlink()
            folders.update(p for p in target.parents if root in p.parents)
        for folder in sorted(folders, key=lambda p: len(p.parts), reverse=True):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty

    def _remove_left_temporaries(self) -> None:
        """Remove the temporary files of atomic writes that an earlier run, killed
        (SIGKILL, a power cut), left in its folder: under the lock no other run writes
        there, and this process's writes under way are kept. Only names of the form
        :data:`robotprint.atomic.TEMPORARY_NAME` go, never another hidden file."""
        for root, _, files in os.walk(self.path):
            for name in files:
                if atomic.left_behind(Path(root) / name):
                    with contextlib.suppress(OSError):
                        (Path(root) / name).unlink()

    def _write(self, status: str, files: list[str]) -> None:
        from robotprint import __version__

        data = {
            "robotprint": __version__,
            "command": self.command,
            "status": status,
            "started": self.started,
            "finished": None if status == "running" else time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "pid": os.getpid(),
            "identity": self.identity,
            "files": files,
            "foreign": self.foreign,
        }
        atomic.write_text(self.path / MANIFEST, json.dumps(data, indent=2) + "\n")

    def files(self) -> list[str]:
        """The run's files now in the folder (everything but the manifest, hidden files
        and what was there before the run and is not the run's)."""
        foreign = set(self.foreign)
        return [e for e in _entries(self.path) if e != MANIFEST and e not in foreign]

    def finish(self, status: str = "complete") -> None:
        """Write the manifest with the run's files and ``status``; release the lock."""
        try:
            if self.locked:
                self._write(status, self.files())
        finally:
            self.release()

    def abandon(self) -> None:
        """The run wrote nothing (bad input found late): undo the folder, and the
        folders above it that this run made, if this run made it; else record the run
        as failed."""
        if self.locked and self.made and not self.files():
            with contextlib.suppress(OSError):
                (self.path / MANIFEST).unlink()
            self.release()
            for folder in self.made:
                try:
                    folder.rmdir()
                except OSError:  # something else was put there meanwhile: keep it
                    break
            return
        self.finish("failed")

    def release(self) -> None:
        """Remove the lock if this run holds it."""
        if self.locked:
            with contextlib.suppress(FileNotFoundError):
                (self.path / LOCK).unlink()
            with _HELD_GUARD:
                _HELD.discard(str(self.path.resolve()))
            self.locked = False
