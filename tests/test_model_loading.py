"""Loading models: MJCF errors, ``.osim`` conversion on demand and its cache."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import tsmc
from tsmc.errors import FileFormatError
from tsmc.model.loading import cache_dir, converter_sources, load_model, load_model_any


def test_load_model_raises_file_format_error(tmp_path):
    path = tmp_path / "schema.xml"
    path.write_text("<mujoco>\n<worldbody>\n<bogus/>\n</worldbody>\n</mujoco>\n")
    with pytest.raises(FileFormatError) as info:
        load_model(path)
    assert info.value.path == str(path) and info.value.line == 3
    assert "\n" not in str(info.value)


def test_osim_models_are_converted_once_and_cached(data_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("TSMC_CACHE_DIR", str(tmp_path / "cache"))
    source = data_dir / "constrained" / "closed_kinematic_chain.osim"
    first = load_model_any(source)
    entries = list((tmp_path / "cache").glob("*.mjb"))
    assert cache_dir() == tmp_path / "cache" and len(entries) == 1
    second = load_model_any(source)  # from the binary entry: the same compiled model
    assert (first.nq, first.nbody, first.neq) == (second.nq, second.nbody, second.neq)
    np.testing.assert_array_equal(first.body_pos, second.body_pos)
    np.testing.assert_array_equal(first.eq_data, second.eq_data)
    names = [mujoco.mj_id2name(first, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(first.njnt)]
    assert names == [mujoco.mj_id2name(second, mujoco.mjtObj.mjOBJ_JOINT, j)
                     for j in range(second.njnt)]
    entries[0].write_text("<mujoco><broken")  # a damaged entry is replaced
    third = load_model_any(source)
    assert third.nq == first.nq and b"<broken" not in entries[0].read_bytes()
    copy = tmp_path / "Copy.OSIM"
    copy.write_bytes(source.read_bytes() + b"\n")  # other bytes: another entry
    load_model_any(copy)
    assert len(list((tmp_path / "cache").glob("*.mjb"))) == 2
    with pytest.raises(FileFormatError, match="no such file"):
        load_model_any(tmp_path / "absent.osim")


def test_a_truncated_cache_entry_is_replaced_silently(data_dir, tmp_path, monkeypatch,
                                                     capfd):
    """A cut-off ``.mjb`` (an interrupted write) is converted again: MuJoCo's warning about
    it reaches neither the terminal nor a ``MUJOCO_LOG.TXT`` in the working directory."""
    monkeypatch.setenv("TSMC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    source = data_dir / "constrained" / "closed_kinematic_chain.osim"
    first = load_model_any(source)
    (entry,) = (tmp_path / "cache").glob("*.mjb")
    entry.write_bytes(entry.read_bytes()[:40])
    capfd.readouterr()
    handler = mujoco.get_mju_user_warning()  # the session's (tests/conftest.py)
    again = load_model_any(source)
    assert again.nq == first.nq and entry.stat().st_size > 40
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert mujoco.get_mju_user_warning() is handler  # the handler is restored


def test_a_truncated_cached_conversion_is_replaced_silently(data_dir, tmp_path, monkeypatch,
                                                           capfd):
    """A cut-off ``<key>.xml`` (with its ``.mjb`` gone) is converted again and replaced."""
    monkeypatch.setenv("TSMC_CACHE_DIR", str(tmp_path / "cache"))
    source = data_dir / "constrained" / "closed_kinematic_chain.osim"
    first = load_model_any(source)
    (binary,) = (tmp_path / "cache").glob("*.mjb")
    (text,) = (tmp_path / "cache").glob("*.xml")
    binary.unlink()
    whole = text.read_text()
    text.write_text(whole[: len(whole) // 2])
    capfd.readouterr()
    again = load_model_any(source)
    assert again.nq == first.nq and text.read_text() == whole
    assert capfd.readouterr() == ("", "")


def test_runtime_never_imports_the_converter():
    """Pipelines and an MJCF load leave ``tsmc.osim`` unimported (a fresh interpreter)."""
    code = (
        "import sys\n"
        "import tsmc.pipelines.analyze, tsmc.pipelines.ik, tsmc.pipelines.cmc\n"
        "import tsmc.pipelines.tsdik, tsmc.pipelines.simulate\n"
        "from tsmc.model.loading import default_model_path, load_model_any\n"
        "with default_model_path() as path:\n"
        "    load_model_any(path)\n"
        "print(sorted(m for m in sys.modules if m.startswith('tsmc.osim')))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == "[]"


def test_model_package_does_not_import_plant():
    code = (
        "import sys\n"
        "import tsmc.model.coordinates, tsmc.model.coupling, tsmc.model.keys\n"
        "import tsmc.model.loading, tsmc.model.summary, tsmc.model.summary_text\n"
        "print(sorted(m for m in sys.modules if m.startswith(('tsmc.plant', 'tsmc.osim'))))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == "[]"


def test_converter_sources_cover_every_module_the_converter_imports():
    """The cache key's sources (read from the import statements) hold every tsmc module a
    fresh interpreter has loaded after importing the converter, e.g. the coupling records'
    :mod:`tsmc.model.functions` and the muscle records' :mod:`tsmc.muscles.muscle_set`;
    no pipeline or CLI module (their changes do not change a conversion)."""
    code = (
        "import sys\n"
        "import tsmc.osim.convert\n"
        "print(' '.join(sorted(m.__file__ for n, m in sys.modules.items()\n"
        "                      if n == 'tsmc' or n.startswith('tsmc.'))))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    loaded = {Path(p).resolve() for p in result.stdout.split()}
    sources = set(converter_sources())
    assert len(loaded) > 40 and loaded <= sources
    package = Path(tsmc.__file__).resolve().parent
    assert {package / "model" / "functions.py", package / "muscles" / "muscle_set.py",
            package / "osim" / "convert.py"} <= sources
    assert not any(p.is_relative_to(package / "pipelines") for p in sources)
