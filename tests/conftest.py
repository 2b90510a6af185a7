"""Shared fixtures: the reference data in ../shared/data and the OpenSim oracle."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from gl_probe import use_headless_gl
from threadpoolctl import threadpool_limits

REPO_ROOT = Path(__file__).resolve().parents[1]
use_headless_gl()  # before the tests import MuJoCo, which fixes its OpenGL backend then


def _shared_data() -> Path:
    env = os.environ.get("TSMC_SHARED_DATA")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """``../shared/data`` (or ``$TSMC_SHARED_DATA``); skips the test when it is absent."""
    path = _shared_data()
    if not path.is_dir():
        pytest.skip(f"reference data not found at {path} (set TSMC_SHARED_DATA)")
    return path


@pytest.fixture(scope="session")
def opensim():
    """The ``opensim`` package, used only as an oracle; skips when it is not installed."""
    opensim = pytest.importorskip("opensim", reason="opensim (test-only oracle) is not installed")
    # OpenSim opens opensim.log in the working directory of its first message, and it
    # changes directory to a model's folder while loading it: without this, the log lands
    # beside the reference data.
    opensim.Logger.removeFileSink()
    return opensim


@pytest.fixture(scope="session", autouse=True)
def _one_blas_thread():
    """Small matrices: one BLAS thread is 2-3x faster than two (as the CLI runs)."""
    with threadpool_limits(limits=1):
        yield


def _files(folder: Path, *, recursive: bool) -> set[Path]:
    if not folder.is_dir():
        return set()
    found = folder.rglob("*") if recursive else folder.iterdir()
    return {p for p in found if p.is_file()}


@pytest.fixture(scope="session", autouse=True)
def _no_stray_files():
    """Tests write only into temporary folders: after the session, no new file stands at
    the top of the repository (logs such as ``opensim.log`` and ``MUJOCO_LOG.TXT``) or
    anywhere in the reference data."""
    watched = ((REPO_ROOT, False), (_shared_data(), True))
    before = [_files(folder, recursive=r) for folder, r in watched]
    yield
    stray = sorted(str(p) for (folder, r), old in zip(watched, before, strict=True)
                   for p in _files(folder, recursive=r) - old)
    assert not stray, f"tests wrote outside their temporary folders: {stray}"
