"""Shared fixtures: the reference data in ../shared/data and the OpenSim oracle."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from gl_probe import use_headless_gl
from threadpoolctl import threadpool_limits

REPO_ROOT = Path(__file__).resolve().parents[1]
HOME_CACHE = Path.home() / ".cache" / "tsmc"

# The model cache of the session: a temporary folder unless the caller chose one (CI and
# the test commands of the README set TSMC_CACHE_DIR to reuse conversions across runs).
# Set at import, before any test loads a model; subprocesses inherit it.
_OWN_CACHE = None
if not os.environ.get("TSMC_CACHE_DIR"):
    _OWN_CACHE = tempfile.mkdtemp(prefix="tsmc-test-cache-")
    os.environ["TSMC_CACHE_DIR"] = _OWN_CACHE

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


@pytest.fixture(scope="session")
def loaded_modules():
    """``loaded_modules(code, prefixes)``: the names of the modules starting with one of
    ``prefixes`` that a fresh interpreter has loaded after running ``code``, sorted."""

    def run(code: str, prefixes: tuple[str, ...]) -> list[str]:
        code += (f"\nimport sys\nprint(' '.join(sorted(m for m in sys.modules "
                 f"if m.startswith({prefixes!r}))))\n")
        result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                check=True)
        return result.stdout.split()

    return run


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
def _mujoco_warnings_collected():
    """MuJoCo's warnings go to a list for the session, not to the terminal and to
    ``MUJOCO_LOG.TXT`` in the working directory (as the command line handles them)."""
    import mujoco

    seen: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(seen.append)
    yield seen
    mujoco.set_mju_user_warning(previous)


def _snapshot(folder: Path, *, recursive: bool) -> dict[Path, int]:
    """File → modification time [ns] of the files in ``folder``."""
    snapshot = {}
    for path in _files(folder, recursive=recursive):
        try:
            snapshot[path] = path.stat().st_mtime_ns
        except OSError:  # removed meanwhile
            continue
    return snapshot


def watched_folders() -> tuple[tuple[Path, bool], ...]:
    """Folders no test may write into: the top of the repository and the working directory
    (logs such as ``opensim.log`` and ``MUJOCO_LOG.TXT``) and all of the reference data.
    The user's model cache is checked by :func:`stray_cache_entries`."""
    cwd = Path.cwd()
    folders = [(REPO_ROOT, False), (_shared_data(), True)]
    if cwd not in (REPO_ROOT, HOME_CACHE) and not cwd.is_relative_to(tempfile.gettempdir()):
        folders.append((cwd, False))
    return tuple(folders)


def stray_files(before: list[dict[Path, int]],
                folders: tuple[tuple[Path, bool], ...]) -> list[str]:
    """Files created or modified in ``folders`` since the snapshots ``before``."""
    stray = []
    for (folder, recursive), old in zip(folders, before, strict=True):
        for path, mtime in _snapshot(folder, recursive=recursive).items():
            if old.get(path) != mtime:
                stray.append(str(path))
    return sorted(stray)


def stray_cache_entries(before: dict[Path, int], session_cache: Path) -> list[str]:
    """Entries new or modified in the user's cache (``~/.cache/tsmc``) since ``before`` that
    the session also made in its own cache: a conversion the tests wrote to the user's
    cache. Entries are named by content hash, so entries that other processes of the user
    write meanwhile (other models, other versions) are not counted."""
    made = {p.name for p in _files(session_cache, recursive=False)}
    return sorted(str(p) for p, mtime in _snapshot(HOME_CACHE, recursive=False).items()
                  if before.get(p) != mtime and p.name in made)


@pytest.fixture(scope="session", autouse=True)
def _no_stray_files():
    """Tests write only into temporary folders: after the session, no file in
    :func:`watched_folders` is new or modified, and no conversion of the session went to
    the user's cache (:func:`stray_cache_entries`)."""
    folders = watched_folders()
    before = [_snapshot(folder, recursive=r) for folder, r in folders]
    cache_before = _snapshot(HOME_CACHE, recursive=False)
    yield
    stray = stray_files(before, folders)
    stray += stray_cache_entries(cache_before, Path(os.environ["TSMC_CACHE_DIR"]))
    if _OWN_CACHE is not None:
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)
    assert not stray, f"tests wrote outside their temporary folders: {stray}"
