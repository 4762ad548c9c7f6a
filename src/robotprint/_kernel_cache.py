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


def cache_folders() -> list[Path]:
    """Every folder where Numba may keep compiled code of the package's source files.

    The ``__pycache__`` beside each folder of sources, and the folders that Numba's
    locators name for it under ``NUMBA_CACHE_DIR`` (when set) and under the per-user
    cache. Each of those is Numba's per-source-folder subfolder (named by a hash of the
    folder's path), so it holds only this package's kernels.
    """
    sources = sorted({path.parent for path in _PACKAGE.rglob("*.py")})
    folders = [source / "__pycache__" for source in sources]
    try:
        from numba.core import caching, config

        locators = [caching.UserWideCacheLocator]
        if config.CACHE_DIR:
            locators.append(caching.UserProvidedCacheLocator)
        for source in sources:
            for locator in locators:
                # The function only gives the locator a line number; the folder is the
                # source folder's.
                folders.append(Path(locator(ensure_fresh, str(source / "__init__.py"))
                                    .get_cache_path()))
    except Exception:  # noqa: BLE001 - a Numba without these locators: beside the sources only
        pass
    return folders


#: A folder's record of the sources its kernels were compiled from.
STAMP = "robotprint-sources.sha256"


def ensure_fresh() -> None:
    """Drop stale cached kernels once per process (cheap after the first call).

    Each cache folder (:func:`cache_folders`) records the sources' hash its kernels
    were compiled from; a folder whose record is missing or differs loses its kernels.
    The folders beside the sources are made if missing, so that their record is there
    before Numba writes to them; the others are left alone until Numba makes them.
    """
    global _checked
    if _checked:
        return
    _checked = True
    current = source_digest()
    for folder in cache_folders():
        if folder.parent.is_relative_to(_PACKAGE):
            with contextlib.suppress(OSError):
                folder.mkdir(exist_ok=True)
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
