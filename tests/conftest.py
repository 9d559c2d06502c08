"""Shared test fixtures. The model roots default to ``../shared`` in the root conftest.py;
tests that need other behaviour (e.g. the offline errors) change them with ``monkeypatch``.
"""

from __future__ import annotations

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"



@pytest.fixture(scope="session")
def shared_dir() -> pathlib.Path:
    """``<repo>/../shared`` (it may not exist: tests that need a file in it check)."""
    return SHARED


@pytest.fixture(scope="session")
def so_arm100_root() -> pathlib.Path:
    """Root of the SO-ARM100 repository copy: ``$LABKIT_SO_ARM100_ROOT`` or ``../shared/so-arm100``."""
    return pathlib.Path(os.environ.get("LABKIT_SO_ARM100_ROOT", SHARED / "so-arm100"))
