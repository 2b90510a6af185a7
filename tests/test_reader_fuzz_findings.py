"""Inputs found by examples/benchmarks/fuzz.py that once escaped as untyped exceptions."""

from __future__ import annotations

import pytest

from tsmc.errors import FileFormatError
from tsmc.io.loads import read_external_loads
from tsmc.io.setups import read_ik_setup
from tsmc.model.loading import compile_mjcf_text


def test_an_unknown_xml_encoding_is_a_format_error(tmp_path):
    path = tmp_path / "setup.xml"
    path.write_text('<?xml version="1.0" encoding="UTF-x"?>\n<OpenSimDocument/>\n')
    with pytest.raises(FileFormatError, match=r"setup.xml:1: .*unknown encoding"):
        read_ik_setup(path)


def test_a_datafile_name_too_long_for_the_file_system_is_a_format_error(data_dir, tmp_path):
    text = (data_dir / "gait2354" / "subject01_walk1_grf.xml").read_text()
    path = tmp_path / "loads.xml"
    path.write_text(text.replace("subject01_walk1_grf.mot", "a" * 300 + ".mot"))
    with pytest.raises(FileFormatError, match="cannot name a file"):
        read_external_loads(path)


def test_mujoco_rejecting_a_converted_model_is_a_format_error():
    with pytest.raises(FileFormatError, match=r"m.osim: MuJoCo cannot compile"):
        compile_mjcf_text("<mujoco><worldbody><geom type='nope'/></worldbody></mujoco>",
                          "m.osim")
