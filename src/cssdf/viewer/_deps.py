"""The viewer's optional dependencies (the ``view`` extra: viser, which brings trimesh)."""

from __future__ import annotations

import importlib

from ..errors import MissingDependencyError


def require(name: str):
    """The module ``name`` (viser or trimesh), or a ``MissingDependencyError`` saying how to install it."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        raise MissingDependencyError(
            f"the viewer needs {name} (the 'view' extra): pip install 'cssdf[view]' (viser 1.1.1)"
        ) from exc
