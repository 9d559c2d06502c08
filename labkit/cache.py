"""Where labkit and MuJoCo Menagerie keep what they download: one place says it.

``cache_dir()``: labkit's own cache (the SO-ARM 101 URDF, the OpenGL probe record),
``$LABKIT_CACHE_DIR`` or ``~/.cache/labkit``. ``menagerie_cache_dir()``: where the
``mujoco_menagerie`` package keeps model archives, as that package decides it
(``$MENAGERIE_CACHE_DIR`` or its default). The grader binds both into its sandbox.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir", "menagerie_cache_dir"]


def cache_dir() -> Path:
    """labkit's download cache: ``$LABKIT_CACHE_DIR``, default ``~/.cache/labkit``."""
    env = os.environ.get("LABKIT_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "labkit"


def menagerie_cache_dir() -> Path:
    """The Menagerie download cache (``$MENAGERIE_CACHE_DIR``, else the package's default)."""
    import mujoco_menagerie  # here: its import costs ~0.1 s, which gl's callers should not pay

    return Path(mujoco_menagerie.Cache().dir).expanduser()
