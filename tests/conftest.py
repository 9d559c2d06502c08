"""Shared test setup: the offline robot model copies in ``../shared`` beside the checkout.

When ``<repo>/../shared/menagerie`` and ``<repo>/../shared/so-arm100`` exist, the model
roots point there unless the environment already says otherwise, so the suite runs
offline from any clone placed next to ``shared/``. Tests that need other behaviour
(e.g. the offline errors) change the variables with ``monkeypatch``.
"""

from __future__ import annotations

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"

if (SHARED / "menagerie").is_dir():
    os.environ.setdefault("MENAGERIE_ROOT", str(SHARED / "menagerie"))
if (SHARED / "so-arm100").is_dir():
    os.environ.setdefault("LABKIT_SO_ARM100_ROOT", str(SHARED / "so-arm100"))


@pytest.fixture(scope="session")
def shared_dir() -> pathlib.Path:
    """``<repo>/../shared`` (it may not exist: tests that need a file in it check)."""
    return SHARED


@pytest.fixture(scope="session")
def so_arm100_root() -> pathlib.Path:
    """Root of the SO-ARM100 repository copy: ``$LABKIT_SO_ARM100_ROOT`` or ``../shared/so-arm100``."""
    return pathlib.Path(os.environ.get("LABKIT_SO_ARM100_ROOT", SHARED / "so-arm100"))
