"""Keep Numba's on-disk cache in step with the package's source.

Numba invalidates a cached kernel when *its own* source file changes, but not when a
function it calls from another file does (``electrostatics.point_charge``, which
``coulomb.field_at`` inlines, say). So before the first kernel is loaded, this module
hashes every source file of the package; when the hash differs from the one recorded
beside the cache, it removes the package's cached kernels, which Numba then compiles
afresh: in the ``__pycache__`` folders beside the sources and wherever else Numba may
have put them (``NUMBA_CACHE_DIR``, or the per-user folder Numba falls back to where the
package's folders cannot be written), found by Numba's own cache locators.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import warnings
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_checked = False


@functools.cache
def source_digest() -> str:
    """SHA-256 over the package's Python sources (paths and contents).

    Read once per process: the modules it names are imported once too.
    """
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        digest.update(str(path.relative_to(_PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def cache_folders() -> list[tuple[Path, bool]]:
    """Every folder where Numba may keep compiled code of the package's source files,
    each with whether :func:`ensure_fresh` makes it when it is missing.

    The ``__pycache__`` beside each folder of sources (made), and the folders that
    Numba's locators name for it under ``NUMBA_CACHE_DIR`` when set (made: Numba writes
    there first) and under the per-user cache (made only where the ``__pycache__`` cannot
    be written, where Numba falls back to it). Each of those is Numba's per-source-folder
    subfolder, named by a hash of the folder's path as the modules were imported (which
    a symbolic link makes differ from the resolved one, so both are named), so it holds
    only this package's kernels.
    """
    imported = Path(os.path.abspath(__file__)).parent
    relative = sorted({path.parent.relative_to(_PACKAGE) for path in _PACKAGE.rglob("*.py")})
    folders = []
    for part in relative:
        pycache = _PACKAGE / part / "__pycache__"
        folders.append((pycache, True))
        writable = os.access(pycache if pycache.is_dir() else pycache.parent, os.W_OK)
        for root in dict.fromkeys([_PACKAGE, imported]):
            for locator, make in _locators(writable):
                # The function only gives the locator a line number; the folder is the
                # source folder's.
                folders.append((Path(locator(ensure_fresh, str(root / part / "__init__.py"))
                                     .get_cache_path()), make))
    return folders


def _locators(writable: bool) -> list[tuple[type, bool]]:
    """Numba's per-user locator (made where ``__pycache__`` is not ``writable``) and,
    with ``NUMBA_CACHE_DIR`` set, its user-provided one (made); public names from Numba
    0.62, underscored before."""
    from numba.core import caching, config

    def named(name: str):
        return getattr(caching, name, None) or getattr(caching, "_" + name, None)

    found = [(named("UserWideCacheLocator"), not writable)]
    if config.CACHE_DIR:
        found.append((named("UserProvidedCacheLocator"), True))
    if any(locator is None for locator, _ in found):
        warnings.warn("robotprint cannot find Numba's cache locators: after editing "
                      "robotprint's sources, delete Numba's cache folders yourself",
                      RuntimeWarning, stacklevel=2)
        return []
    return found


#: A folder's record of the sources its kernels were compiled from.
STAMP = "robotprint-sources.sha256"


def ensure_fresh() -> None:
    """Drop stale cached kernels once per process (cheap after the first call).

    Each cache folder (:func:`cache_folders`) records the sources' hash its kernels
    were compiled from; a folder whose record is missing or differs loses its kernels.
    The folders Numba writes to are made if missing, so that their record is there
    before Numba's first kernel (which the next process would otherwise drop); the
    others are left alone until Numba makes them.
    """
    global _checked
    if _checked:
        return
    _checked = True
    current = source_digest()
    for folder, make in cache_folders():
        if make:
            with contextlib.suppress(OSError):
                folder.mkdir(parents=True, exist_ok=True)
        if not folder.is_dir():
            continue
        stamp = folder / STAMP
        with contextlib.suppress(OSError):
            if stamp.read_text() == current:
                continue
        for cached in [*folder.glob("*.nbi"), *folder.glob("*.nbc")]:
            with contextlib.suppress(OSError):
                cached.unlink()
        with contextlib.suppress(OSError):
            stamp.write_text(current)
