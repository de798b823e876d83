"""Shared test fixtures: the real data folder, off-screen rendering."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")

REPO = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    """``$VESSELVTK_DATA`` or ``../shared/data`` beside the repository."""
    env = os.environ.get("VESSELVTK_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


def pytest_configure(config):
    # pytest-pyvista's image cache (tests/test_views.py), unless given on the command line
    if hasattr(config.option, "image_cache_dir") and config.option.image_cache_dir is None:
        config.option.image_cache_dir = "tests/image_cache"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real trees; tests that use it skip where it does not exist."""
    path = shared_data_dir()
    if not path.is_dir():
        pytest.skip(f"real data folder {path} not found")
    return path


@pytest.fixture(autouse=True, scope="session")
def _off_screen():
    try:
        import pyvista as pv
    except ImportError:  # pragma: no cover
        return
    pv.OFF_SCREEN = True
