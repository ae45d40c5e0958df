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
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    import numba

    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "cssdf" / "numba" / kernel_digest()
    try:
        base.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # unwritable home: numba falls back to __pycache__ next to the sources
    numba.config.CACHE_DIR = str(base)


configure()
