"""Every output destination is checked before any work; a closed stdout pipe is quiet."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from tsmc.cli.main import EXIT_BROKEN_PIPE, main

from tsmc.errors import InputError
from tsmc.io.destinations import check_output_file, check_output_folder

ROOT = Path(__file__).resolve().parents[1]
ARM = str(ROOT / "models" / "arm26.xml")
TRIAL = str(ROOT / "examples" / "data" / "arm26_reach.trc")
GOALS = str(ROOT / "examples" / "data" / "arm26_reach_goals.sto")
IS_ROOT = os.geteuid() == 0

# (argv before the destination, the option, what it names, the functions doing the work)
CASES = {
    "ik -o": (["ik", TRIAL, "--model", ARM], "-o", "folder", ["tsmc.pipelines.ik.run_ik"]),
    "ik --json": (["ik", TRIAL, "--model", ARM], "--json", "file",
                  ["tsmc.pipelines.ik.run_ik"]),
    "cmc -o": (["cmc", GOALS, "--model", ARM], "-o", "folder",
               ["tsmc.model.loading.load_model_any", "tsmc.pipelines.cmc.run_cmc"]),
    "cmc --json": (["cmc", GOALS, "--model", ARM], "--json", "file",
                   ["tsmc.model.loading.load_model_any", "tsmc.pipelines.cmc.run_cmc"]),
    "analyze -o": (["analyze", ARM, "--coordinates", GOALS], "-o", "folder",
                   ["tsmc.model.loading.load_model_any"]),
    "convert -o": (["convert", "model.osim"], "-o", "file", ["tsmc.osim.convert.convert_osim"]),
    "compare --output": (["compare", GOALS, GOALS], "--output", "file",
                         ["tsmc.reports.compare.run_compare"]),
    "compare --json": (["compare", GOALS, GOALS], "--json", "file",
                       ["tsmc.reports.compare.run_compare"]),
    "inspect --json": (["inspect", ARM], "--json", "file", ["tsmc.model.loading.load_model"]),
}
BAD = ("file_or_folder", "under_file", "unwritable", "proc")


def _destination(tmp_path: Path, names: str, bad: str) -> str:
    """A bad destination of kind ``bad`` for an option naming a ``names`` (folder/file)."""
    (tmp_path / "plain.txt").write_text("x")
    (tmp_path / "folder").mkdir()
    if bad == "file_or_folder":  # a folder that is a file, a file that is a folder
        return str(tmp_path / ("plain.txt" if names == "folder" else "folder"))
    if bad == "under_file":
        return str(tmp_path / "plain.txt" / "out")
    if bad == "unwritable":
        # root ignores permissions: /proc/self is a folder that nobody can write in
        folder = Path("/proc/self") if IS_ROOT else tmp_path / "read-only"
        if not IS_ROOT:
            folder.mkdir(mode=0o555)
        return str(folder if names == "folder" else folder / "out.json")
    return "/proc/tsmc-no-such-folder" + ("" if names == "folder" else "/out.json")


def _tree(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.mark.parametrize("bad", BAD)
@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_destination_fails_first_in_one_line(case, bad, tmp_path, monkeypatch, capsys):
    argv, option, names, work = CASES[case]
    for target in work:
        module, _, name = target.rpartition(".")

        def started(*args, _target=target, **kwargs):
            raise AssertionError(f"{_target} called before the outputs were checked")

        monkeypatch.setattr(f"{module}.{name}", started)
    destination = _destination(tmp_path, names, bad)
    monkeypatch.chdir(tmp_path)
    before = _tree(tmp_path)
    try:
        code = main([*argv, option, destination])
    finally:
        if not IS_ROOT and (tmp_path / "read-only").exists():
            (tmp_path / "read-only").chmod(0o755)
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert captured.err.startswith(f"tsmc: error: {destination}: ")
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
    assert captured.out == ""
    assert _tree(tmp_path) == before


def test_ik_default_outputs_beside_an_unusable_trial_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("tsmc.pipelines.ik.run_ik", pytest.fail)
    (tmp_path / "plain.txt").write_text("x")
    trial = tmp_path / "plain.txt" / "trial.trc"
    assert main(["ik", str(trial), "--model", ARM]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tsmc: error: ") and "plain.txt: is a file, not a folder" in err
    assert err.count("\n") == 1


def test_good_destinations_pass_and_nothing_is_created(tmp_path):
    existing = tmp_path / "existing.json"
    existing.write_text("{}")
    missing = tmp_path / "a" / "b"
    assert check_output_folder(missing, option="-o") == missing
    assert check_output_folder(tmp_path, option="-o") == tmp_path
    assert check_output_file(existing, option="--json") == existing
    assert check_output_file(missing / "x.json", option="--json") == missing / "x.json"
    assert _tree(tmp_path) == {"existing.json"}


def test_messages_say_what_is_wrong(tmp_path):
    (tmp_path / "plain.txt").write_text("x")
    cases = {
        (check_output_folder, tmp_path / "plain.txt"): "is a file, not a folder (-o)",
        (check_output_folder, tmp_path / "plain.txt" / "d"): "plain.txt is a file, not a folder",
        (check_output_file, tmp_path): "is a folder, not a file (-o)",
        (check_output_folder, Path("/proc/tsmc-x")): "cannot create folders in /proc (-o)",
        (check_output_file, Path("/proc/self/x")): "cannot write in /proc/self",
    }
    for (check, path), expected in cases.items():
        with pytest.raises(InputError, match=r"^" + str(path)) as info:
            check(path, option="-o")
        assert expected in str(info.value)


@pytest.mark.parametrize("argv", [
    ["inspect", ARM, "--json", "-"],
    ["inspect", ARM],
    ["compare", GOALS, GOALS],
])
def test_closed_stdout_pipe_exits_141_quietly(argv):
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before anything is written
    try:
        done = subprocess.run([sys.executable, "-m", "tsmc.cli.main", *argv], stdout=write_end,
                              stderr=subprocess.PIPE, text=True, timeout=120, check=False)
    finally:
        os.close(write_end)
    assert done.returncode == EXIT_BROKEN_PIPE == 141
    assert done.stderr == ""
