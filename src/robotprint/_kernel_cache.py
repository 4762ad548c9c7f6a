"""Keep Numba's on-disk cache in step with the package's source.

Numba invalidates a cached kernel when *its own* source file changes, but not when a
function it calls from another file does (``engine.rates`` called by ``integrate/seed.py``,
say). So before the first kernel is loaded, this module hashes every source file of the
package; when the hash differs from the one recorded beside the cache, it removes the
package's cached kernels, which Numba then compiles afresh.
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


def ensure_fresh() -> None:
    """Drop stale cached kernels once per process (cheap after the first call)."""
    global _checked
    if _checked:
        return
    _checked = True
    stamp = _PACKAGE / "__pycache__" / "kernels.sha256"
    current = source_digest()
    with contextlib.suppress(OSError):
        if stamp.read_text() == current:
            return
    for cached in list(_PACKAGE.rglob("__pycache__/*.nbi")) + list(
            _PACKAGE.rglob("__pycache__/*.nbc")):
        with contextlib.suppress(OSError):
            cached.unlink()
    with contextlib.suppress(OSError):
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(current)
