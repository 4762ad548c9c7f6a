"""Atomic file writes: a temporary file in the same folder, then a rename.

A reader (or a resumed run) therefore sees either the old file or the whole new one,
never half of it.

A process about to end on Ctrl-C calls :func:`freeze` first: from then on only its own
thread's writes land, so what the files hold when it says where to resume is what they
hold after it ends, even while a worker thread is still finishing a write.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

#: Guards the freeze, the register of temporary files below and each rename.
_LOCK = threading.Lock()
#: The thread that called :func:`freeze` (the only one whose writes still land), or None.
_frozen_by: int | None = None
#: Temporary files being written, and the thread writing each.
_in_flight: dict[Path, int] = {}


class FrozenError(RuntimeError):
    """A write attempted by another thread after :func:`freeze`; its file is unchanged."""


def freeze() -> None:
    """From now on, land only the calling thread's writes.

    Another thread's write is refused with :class:`FrozenError`: one that starts makes no
    file, one under way does not land, and its final file stays as it was. The temporary
    files of the writes under way are removed now. For a process that is about to end (the
    command line on Ctrl-C): it waits for a rename under way and is not undone. Call it
    again right before the process ends, to remove what a writer under way has made
    meanwhile (one that opens its temporary file by name makes it anew).
    """
    global _frozen_by
    with _LOCK:
        _frozen_by = threading.get_ident()
        for tmp, writer in list(_in_flight.items()):
            if writer != _frozen_by:
                with contextlib.suppress(OSError):
                    tmp.unlink()


def _refuse_if_frozen(final: Path) -> None:
    """Raise FrozenError in a thread other than the freezing one (``_LOCK`` held)."""
    if _frozen_by is not None and _frozen_by != threading.get_ident():
        raise FrozenError(f"'{final}' is not written: the process is stopping")


#: The name :func:`_new_file` gives a temporary file, ``.<final name>.<8 hex digits><suffix>``,
#: where every file robotprint writes has a suffix, its own (``.print.gif.67a9a2cc.gif``).
TEMPORARY_NAME = re.compile(r"^\.(?P<final>.+(?P<suffix>\.[^.]+))\.[0-9a-f]{8}(?P=suffix)$")


def left_behind(path: Path) -> bool:
    """Whether ``path`` is named as a temporary file of an atomic write and is not one
    of this process's writes under way: a write that ended without landing or removing
    it (its process was killed)."""
    with _LOCK:
        return bool(TEMPORARY_NAME.match(path.name)) and path not in _in_flight


def _new_file(final: Path, suffix: str) -> Path:
    """Make a new empty hidden file beside ``final`` with the usual permissions (0666
    less the umask, which the system applies: tempfile's 0600 would make results private,
    and reading the umask means setting it, which races with other threads' files)."""
    for _ in range(100):
        tmp = final.parent / f".{final.name}.{secrets.token_hex(4)}{suffix}"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:
            continue
        except OSError as exc:  # name the file asked for, not the temporary one
            raise OSError(exc.errno, exc.strerror, str(final)) from None
    raise FileExistsError(f"no free temporary name beside '{final}'")


def _land(tmp: Path, final: Path) -> None:
    with _LOCK:
        _refuse_if_frozen(final)
        os.replace(tmp, final)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    Parameters
    ----------
    path : path-like
        The final file.
    suffix : str, optional
        Suffix of the temporary file (some writers, such as ``numpy.savez``, need the
        right one). Defaults to the suffix of ``path``.

    Raises
    ------
    FrozenError
        Another thread has called :func:`freeze`.
    """
    final = Path(path)
    with _LOCK:  # so that a freeze sees every temporary file made
        _refuse_if_frozen(final)
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp_path = _new_file(final, suffix or final.suffix)
        _in_flight[tmp_path] = threading.get_ident()
    try:
        yield tmp_path
        _land(tmp_path, final)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        if isinstance(exc, OSError) and exc.filename == str(tmp_path):
            raise OSError(exc.errno, exc.strerror, str(final)) from None
        raise
    finally:
        with _LOCK:
            _in_flight.pop(tmp_path, None)


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_with(path: str | os.PathLike[str], writer: Callable[[IO[bytes]], None]) -> None:
    """Call ``writer`` on a binary file handle and move the result onto ``path``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        writer(handle)
        handle.flush()
        os.fsync(handle.fileno())
