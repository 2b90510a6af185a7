"""The session's guard against files written outside temporary folders can fail."""

from __future__ import annotations

import os
from pathlib import Path

import conftest


def test_the_session_cache_is_not_the_user_cache():
    cache = Path(os.environ["TSMC_CACHE_DIR"])
    assert cache != conftest.HOME_CACHE and not cache.is_relative_to(conftest.REPO_ROOT)


def test_stray_files_sees_a_new_and_a_modified_file(tmp_path):
    folders = ((tmp_path, True),)
    (tmp_path / "old.txt").write_text("a")
    before = [conftest._snapshot(tmp_path, recursive=True)]
    assert conftest.stray_files(before, folders) == []
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "MUJOCO_LOG.TXT").write_text("warning")
    old = tmp_path / "old.txt"
    os.utime(old, ns=(old.stat().st_atime_ns, old.stat().st_mtime_ns + 1_000_000))
    assert conftest.stray_files(before, folders) == sorted(
        [str(old), str(tmp_path / "sub" / "MUJOCO_LOG.TXT")])


def test_a_mujoco_warning_is_collected_not_logged(tmp_path, monkeypatch,
                                                  _mujoco_warnings_collected):
    """A truncated MJB file makes MuJoCo warn (its default handler prints and appends to
    MUJOCO_LOG.TXT in the working directory): the session's handler collects it."""
    import mujoco
    import numpy as np

    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint/><geom size='.1'/></body></worldbody></mujoco>")
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    damaged = tmp_path / "damaged.mjb"
    damaged.write_bytes(buffer.tobytes()[: buffer.size // 2])
    monkeypatch.chdir(tmp_path)
    count = len(_mujoco_warnings_collected)
    try:
        mujoco.MjModel.from_binary_path(str(damaged))
    except ValueError:
        pass
    assert len(_mujoco_warnings_collected) == count + 1
    assert "Truncated" in _mujoco_warnings_collected[-1]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_stray_cache_entries_are_the_sessions_own(tmp_path, monkeypatch):
    home, session = tmp_path / "home", tmp_path / "session"
    home.mkdir()
    session.mkdir()
    monkeypatch.setattr(conftest, "HOME_CACHE", home)
    before = conftest._snapshot(home, recursive=False)
    (session / "abc.mjb").write_bytes(b"1")
    (home / "abc.mjb").write_bytes(b"1")  # the session's conversion, in the user's cache
    (home / "other.mjb").write_bytes(b"2")  # another process's
    assert conftest.stray_cache_entries(before, session) == [str(home / "abc.mjb")]
