"""``cssdf build``: from a URDF to a loadable, evaluated field (docs/build.md). ``build(BuildConfig)``
runs spheres -> data -> train -> ship in one budget; ``evaluate.py`` measures a trained model and chooses
its query settings (also used for the shipped fields)."""

from .config import BuildConfig
from .pipeline import BuildResult, build

__all__ = ["BuildConfig", "BuildResult", "build"]
