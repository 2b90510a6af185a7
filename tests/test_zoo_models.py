"""Every OpenSim model of the reference data converts, and meets the converter goals against
its OpenSim oracle where it has one.

Every ``.osim`` under the reference data (all folders) is converted (through the conversion
cache, :func:`tsmc.model.loading.load_model_any`); a model that does not convert fails. A
model with an ``oracle/ORACLE_*.npz`` is measured by
:func:`tsmc.osim.oracle_check.compare_to_oracle` and held to
:data:`tsmc.osim.oracle_check.GOALS`; the table of all of them is printed at the end (run
with ``-s``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import _shared_data
from test_osim_oracle import ORACLE_MODELS
from tsmc.cli.main import main

from tsmc.model.loading import load_mjcf_text, load_model_any
from tsmc.osim.bodies import LEAST_MASS
from tsmc.osim.oracle_check import Oracle, compare_to_oracle, oracle_table

N_MODELS = 25
"""The ``.osim`` files of the reference data (its README lists them)."""

_TABLE: list = []


def _models() -> list[str]:
    root = _shared_data()
    if not root.is_dir():
        return []
    found = subprocess.run(
        ["find", str(root), "-name", "*.osim"], capture_output=True, text=True, check=True
    ).stdout.split()
    return sorted(os.path.relpath(p, root) for p in found)


def oracle_key(relpath: str) -> str | None:
    """The oracle file key of a model: ``zoo/<Name>.osim`` → ``zoo_<name>``, the development
    models by the oracle README's table, else ``None``."""
    path = Path(relpath)
    if path.parent.name == "zoo":
        return f"zoo_{path.stem.lower()}"
    keys = {model: key for key, model in ORACLE_MODELS.items()}
    return keys.get(relpath)


@pytest.fixture(scope="module", autouse=True)
def _print_table():
    yield
    if _TABLE:
        print("\n" + oracle_table(sorted(_TABLE, key=lambda c: c.name)))


def test_every_model_is_found(data_dir):
    models = _models()
    assert len(models) == N_MODELS, models
    assert sum(oracle_key(m) is not None for m in models) == 16


@pytest.mark.parametrize("relpath", _models() or ["(no reference data)"])
def test_model_converts_and_meets_the_goals(data_dir, relpath):
    m = load_model_any(data_dir / relpath)
    key = oracle_key(relpath)
    if key is None:
        assert m.nbody > 1 and np.all(np.isfinite(m.body_mass))
        return
    oracle = Oracle.from_npz(np.load(data_dir / "oracle" / f"ORACLE_{key}.npz"))
    comparison = compare_to_oracle(m, oracle, name=relpath)
    _TABLE.append(comparison)
    print(f"\n{oracle_table([comparison])}")
    assert comparison.failures() == ()


def test_massless_bodies_get_the_least_mass(data_dir):
    """wrist.osim has no mass at all: its moving bodies carry MuJoCo's least mass, so the
    total is at most 1e-12 kg per body, and bodies welded to a moving one stay at zero."""
    m = load_model_any(data_dir / "zoo" / "wrist.osim")
    given = [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        for b in range(1, m.nbody)
        if m.body_mass[b] > 0.0
    ]
    assert "ulna" in given
    np.testing.assert_array_equal(m.body_mass[m.body_mass > 0.0], LEAST_MASS)
    assert set(m.body_mass[1:]) <= {0.0, LEAST_MASS}
    assert all(m.body_jntnum[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b)] > 0 for b in given)


def test_point_on_line_leaves_only_the_motion_along_the_line(data_dir):
    """bouncing_block.osim holds the block's and the foot's origins on ground's y axis. With
    its line slide at the projection y of the point, the connect residual is the point's
    distance to the line, sqrt(x² + z²); moved by δ along the line it is
    sqrt(x² + z² + δ²): the equality leaves exactly the motion along the line."""
    m = load_model_any(data_dir / "zoo" / "bouncing_block.osim")
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    for name, body in (("lock_block_to_y_axis", "block"), ("lock_foot_to_y_axis", "link2")):
        eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, name)
        slide = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{name}-line_slide")
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
        assert min(eq, slide, b) >= 0
        for _ in range(10):
            d.qpos[:] = m.key_qpos[0] + rng.normal(0.0, 0.5, m.nq)
            mujoco.mj_kinematics(m, d)
            x, y, z = d.xpos[b]
            for delta in (0.0, 0.3):
                d.qpos[m.jnt_qposadr[slide]] = y + delta
                mujoco.mj_forward(m, d)
                rows = (d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id == eq)
                residual = float(np.linalg.norm(d.efc_pos[rows]))
                assert residual == pytest.approx(np.sqrt(x * x + z * z + delta**2), abs=1e-12)


@pytest.mark.parametrize("stem", ["Tug_of_War_Millard", "bouncing_block"])
def test_check_agrees_with_the_stored_oracle(data_dir, opensim, stem):
    """``tsmc convert --check`` computes with OpenSim what the stored oracle holds, at the
    same poses: every figure of the comparison agrees with the stored oracle's. OpenSim's
    assembly tolerance differs (1e-12 here), which moves poses by up to 3e-9 (measured);
    1e-7 in every figure is thirty times that."""
    from tsmc.osim.opensim_oracle import check_against_opensim

    path = data_dir / "zoo" / f"{stem}.osim"
    xml = load_mjcf_text(path)
    computed = check_against_opensim(path, xml, opensim=opensim)
    key = oracle_key(f"zoo/{stem}.osim")
    oracle = Oracle.from_npz(np.load(data_dir / "oracle" / f"ORACLE_{key}.npz"))
    stored = compare_to_oracle(mujoco.MjModel.from_xml_string(xml), oracle, name=path.name)
    print(f"\n--check:\n{oracle_table([computed])}\nstored oracle:\n{oracle_table([stored])}")
    assert computed.n_poses == stored.n_poses == 50
    assert computed.singular_poses == stored.singular_poses
    for field in ("body_error", "marker_error", "rotation_error", "path_median", "path_p95",
                  "arm_median", "arm_p95", "mass_matrix_error", "gravity_error"):
        a, b = getattr(computed, field), getattr(stored, field)
        assert (np.isnan(a) and np.isnan(b)) or abs(a - b) <= 1e-7, field
    assert computed.failures() == stored.failures() == ()


def test_convert_check_prints_the_table(data_dir, opensim, tmp_path, capsys):
    output = tmp_path / "model.xml"
    code = main(["convert", str(data_dir / "zoo" / "Tug_of_War_Millard.osim"), "-o",
                 str(output), "--check", "--check-poses", "5"])
    out = capsys.readouterr().out
    print(out)
    assert code == 0 and output.is_file()
    row = next(line for line in out.splitlines() if line.startswith("Tug_of_War_Millard.osim"))
    assert row.split()[1] == "5" and row.endswith("ok")


def test_convert_check_without_opensim_names_the_package(data_dir, tmp_path, capsys,
                                                         monkeypatch):
    monkeypatch.setitem(sys.modules, "opensim", None)  # import opensim raises ImportError
    output = tmp_path / "model.xml"
    code = main(["convert", str(data_dir / "zoo" / "double_pendulum.osim"), "-o", str(output),
                 "--check"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and not output.exists()
    assert len(err.splitlines()) == 1 and "'opensim'" in err and "not installed" in err
