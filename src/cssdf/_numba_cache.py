"""Where numba keeps cssdf's compiled kernels: a folder keyed by the kernels' source.

numba's own cache checks only the file that defines a function, not the modules whose helpers it inlines,
so an edit in ``robots/_fk_kernels.py`` would leave stale machine code for the oracle's drivers. Keying
the cache folder by a hash of every kernel source makes any edit start from a clean cache. Imported by
``cssdf/__init__`` before any kernel module; an explicit ``NUMBA_CACHE_DIR`` wins.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def kernel_sources() -> list[Path]:
    """Every module that compiles kernels (it imports numba), in a fixed order."""
    root = Path(__file__).parent
    return sorted(p for p in root.rglob("*.py") if "from numba import" in p.read_text(encoding="utf-8"))


def kernel_digest() -> str:
    h = hashlib.sha256()
    for path in kernel_sources():
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def configure() -> None:
    _locked_saves()
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    import numba

    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "cssdf" / "numba" / kernel_digest()
    try:
        base.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # unwritable home: numba falls back to __pycache__ next to the sources
    numba.config.CACHE_DIR = str(base)


def _locked_saves() -> None:
    """numba saves a cache entry by reading its function's index, adding the entry and writing the index
    back, with no lock: two processes compiling the same function at once (``cssdf warmup``'s parts, a
    test's subprocess) could lose an entry or give one the other's data file. Each save holds an
    exclusive lock on a file beside the index for that read-modify-write."""
    try:
        import fcntl

        from numba.core.caching import IndexDataCacheFile
    except ImportError:  # not POSIX, or another numba layout: numba's own behaviour
        return
    save = IndexDataCacheFile.save
    if getattr(save, "_cssdf_locked", False):
        return

    def locked(self, key, data):
        with open(self._index_path + ".lock", "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                return save(self, key, data)
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)

    locked._cssdf_locked = True
    IndexDataCacheFile.save = locked


configure()
