"""Study files for ``tsmc batch``: reading, merging settings, and every bad file as one line
naming the key and its line; the starter study of ``--init``."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from tsmc.cli.main import main

from tsmc.batch import read_study
from tsmc.batch.runner import longest_first, tasks
from tsmc.batch.starter import starter_study
from tsmc.batch.steps import estimated_cost
from tsmc.batch.toml_lines import key_lines, line_of
from tsmc.errors import FileFormatError, TsmcError

REPO_ROOT = Path(__file__).resolve().parents[1]
GOOD = """\
[defaults]
steps = ["ik", "cmc"]
ik = { method = "opt", filter = "none" }

[[subject]]
name = "arm"
model = "arm26.xml"

[[subject.trial]]
name = "a"
markers = "reach.trc"

[[subject.trial]]
name = "b"
markers = "reach.trc"
t0 = 0.1
ik = { filter = 4 }
cmc = { kp = 900, reserve-feedback = false }
"""


@pytest.fixture()
def folder(tmp_path: Path) -> Path:
    shutil.copy(REPO_ROOT / "models" / "arm26.xml", tmp_path / "arm26.xml")
    shutil.copy(REPO_ROOT / "examples" / "data" / "arm26_reach.trc", tmp_path / "reach.trc")
    return tmp_path


def _write(folder: Path, text: str) -> Path:
    path = folder / "study.toml"
    path.write_text(text)
    return path


def test_a_study_is_read_with_paths_relative_to_it_and_settings_merged(folder):
    study = read_study(_write(folder, GOOD))
    assert [(t.subject, t.name) for t in study.trials] == [("arm", "a"), ("arm", "b")]
    assert study.step_count == 4
    ik_a, cmc_a = study.trials[0].steps
    assert ik_a.name == "ik" and ik_a.source == str(folder / "reach.trc")
    assert ik_a.argv == ("--model", str(folder / "arm26.xml"), "--method", "opt",
                         "--filter", "none")
    assert cmc_a.name == "cmc" and cmc_a.source is None  # the ik step's goals
    ik_b, cmc_b = study.trials[1].steps
    # the trial's table merges over the defaults' key by key; its t0 reaches both steps
    assert ik_b.argv == ("--model", str(folder / "arm26.xml"), "--t0", "0.1",
                         "--method", "opt", "--filter", "4")
    assert cmc_b.argv == ("--model", str(folder / "arm26.xml"), "--t0", "0.1",
                          "--kp", "900", "--no-reserve-feedback")


def test_absolute_paths_work(folder, tmp_path):
    elsewhere = tmp_path / "studies"
    elsewhere.mkdir()
    text = GOOD.replace('"arm26.xml"', f'"{folder / "arm26.xml"}"').replace(
        '"reach.trc"', f'"{folder / "reach.trc"}"')
    study = read_study(_write(elsewhere, text))
    assert study.trials[0].steps[0].source == str(folder / "reach.trc")


@pytest.mark.parametrize(("edit", "line", "pattern"), [
    (('name = "a"', 'name = "a"\nmarker = "reach.trc"'), 11,
     r"subject\.trial\.marker: unknown key 'marker'; valid keys: name, markers"),
    (("[defaults]", "[defaults]\nstep = []"), 2, r"defaults\.step: unknown key 'step'"),
    (('model = "arm26.xml"', 'model = "arm26.xml"\nsetup = "x.xml"'), 8,
     r"subject\.setup: unknown key 'setup'"),
    (("[defaults]", "[study]\n[defaults]"), 1, r"study: unknown key 'study'"),
    (('ik = { method = "opt", filter = "none" }', 'ik = { methd = "opt" }'), 3,
     r"defaults\.ik\.methd: unknown ik option 'methd'; valid: .*method"),
    (('ik = { method = "opt", filter = "none" }', 'ik = { method = "fast" }'), 3,
     r"defaults\.ik\.method: argument --method: invalid choice: 'fast'"),
    (('ik = { method = "opt", filter = "none" }', '[defaults.ik]\nfilter = -3'), 4,
     r"defaults\.ik\.filter: argument --filter: expected a cutoff > 0"),
    (('steps = ["ik", "cmc"]', 'steps = ["ik", "fly"]'), 2,
     r"defaults\.steps: unknown step 'fly'; valid steps: c3d, ik, rra, cmc, id, so"),
    (('steps = ["ik", "cmc"]', 'steps = ["scale", "ik"]'), 2,
     r"defaults\.steps: scale is a subject's step, run before its trials: set the "
     r"subject's scale_setup"),
    (('model = "arm26.xml"', 'model = "arm26.xml"\nscale_setup = "arm26.xml"'), 8,
     r"subject\.scale_setup: .*arm26\.xml"),
    (('markers = "reach.trc"\n\n', 'markers = "missing.trc"\n\n'), 11,
     r"subject\.trial\.markers: file not found: missing\.trc"),
    (('model = "arm26.xml"', 'model = "nowhere/arm26.xml"'), 7,
     r"subject\.model: file not found: nowhere/arm26\.xml"),
    (('cmc = { kp = 900', 'cmc = { actuators = "acts.xml", kp = 900'), 18,
     r"subject\.trial\.cmc\.actuators: file not found: acts\.xml"),
    (('name = "b"', 'name = "a"'), 14,
     r"subject\.trial\.name: duplicate trial 'a' of subject 'arm' \(first at line 10\)"),
    (('t0 = 0.1', 't0 = "soon"'), 16, r"subject\.trial\.t0: expected a time \[s\]"),
    (('name = "b"', 'name = "b/c"'), 14, r"subject\.trial\.name: trial name 'b/c' must be"),
    (('steps = ["ik", "cmc"]', 'steps = ["cmc"]'), 9,
     r"subject\.trial: the cmc step needs the trial's goals or an earlier rra or ik "
     r"step"),
    (('steps = ["ik", "cmc"]', 'steps = ["id"]'), 9,
     r"subject\.trial: the id step needs the trial's motion or an earlier rra or ik step"),
    (('[defaults]', '[defaults'), 1, r"not valid TOML"),
])
def test_a_bad_study_is_one_line_naming_the_key_and_line(folder, edit, line, pattern):
    old, new = edit
    assert old in GOOD
    path = _write(folder, GOOD.replace(old, new, 1))
    with pytest.raises(FileFormatError) as info:
        read_study(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}:{line}: "), message
    assert re.search(pattern, message), message


def test_a_duplicate_subject_is_an_error(folder):
    text = GOOD + '\n[[subject]]\nname = "arm"\nmodel = "arm26.xml"\n' \
        '[[subject.trial]]\nname = "a"\nmarkers = "reach.trc"\n'
    with pytest.raises(FileFormatError, match=r":21: subject\.name: duplicate subject 'arm'"):
        read_study(_write(folder, text))


def test_key_lines_follow_arrays_of_tables():
    lines = key_lines(GOOD)
    assert lines[("defaults", "steps")] == 2
    assert lines[("subject", 0, "trial", 1)] == 13
    assert lines[("subject", 0, "trial", 1, "cmc")] == 18
    # keys inside an inline table fall back to the table's key
    assert line_of(lines, ("subject", 0, "trial", 1, "cmc", "kp")) == 18
    assert line_of(lines, ("nothing",)) is None


def test_the_cli_reports_a_bad_study_in_one_line_exit_2(folder, tmp_path, capsys):
    path = _write(folder, GOOD.replace('name = "b"', 'name = "a"'))
    assert main(["batch", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"tsmc: error: {path}:14: subject.trial.name: duplicate trial")
    assert "\n" not in err and not (tmp_path / "out").exists()


@pytest.mark.parametrize("shard", ["0/2", "3/2", "1", "a/b"])
def test_a_bad_shard_is_an_input_error(folder, tmp_path, shard, capsys):
    path = _write(folder, GOOD)
    assert main(["batch", str(path), "-o", str(tmp_path / "out"), "--shard", shard]) == 2
    assert "--shard" in capsys.readouterr().err


def test_the_starter_study_of_the_gait_folder_reads(data_dir, tmp_path):
    study_file = tmp_path / "study.toml"
    study_file.write_text(starter_study(data_dir / "gait2354", study_file))
    study = read_study(study_file)
    names = {t.name for t in study.trials}
    assert {"subject01_walk1", "subject01_walk1_simulated", "subject01_static"} <= names
    walk = next(t for t in study.trials if t.name == "subject01_walk1")
    (ik,) = walk.steps
    assert "--setup" in ik.argv and ik.source.endswith("subject01_walk1.trc")


def test_the_starter_study_of_the_c3d_folder_converts_then_tracks(data_dir, tmp_path):
    study_file = tmp_path / "study.toml"
    text = starter_study(data_dir / "c3d", study_file)
    assert 'steps = ["c3d", "ik"]' in text  # its loads come from the c3d step
    study_file.write_text(text.replace('"MODEL.osim"', json.dumps(
        str(data_dir / "gait2354" / "subject01_simbody.osim"))))
    (walking,) = [t for t in read_study(study_file).trials if t.name == "walking2"]
    assert [s.name for s in walking.steps] == ["c3d", "ik"]
    assert walking.steps[0].source.endswith("walking2.c3d") and walking.steps[1].source is None


def test_the_starter_study_names_the_scale_setup_for_the_user_to_enable(data_dir, tmp_path):
    text = starter_study(data_dir / "gait2354", tmp_path / "study.toml")
    assert re.search(r'^# scale_setup = ".*subject01_Setup_Scale\.xml"', text, re.M), text


def test_init_writes_a_study_and_keeps_an_existing_one(folder, tmp_path, capsys):
    out = tmp_path / "init"
    assert main(["batch", "--init", str(folder), "-o", str(out)]) == 0
    text = (out / "study.toml").read_text()
    assert 'markers = "../reach.trc"' in text  # relative to the study file
    assert "MODEL.osim" in text  # no .osim in the folder: a placeholder to edit
    assert main(["batch", "--init", str(folder), "-o", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["batch", "--init", str(folder), "-o", str(out), "--force"]) == 0


def test_errors_are_tsmc_errors(folder):
    with pytest.raises(TsmcError, match="cannot read the study file"):
        read_study(folder / "none.toml")


def test_trials_are_handed_out_costliest_first(folder, tmp_path):
    """ik + cmc over 1 s (a, b; a tie keeps the study's order), then ik + cmc over 0.2 s
    (d), then ik alone over 1 s (c): cmc costs ten times ik per second of motion."""
    text = GOOD + ('[[subject.trial]]\nname = "c"\nmarkers = "reach.trc"\nsteps = ["ik"]\n'
                   '[[subject.trial]]\nname = "d"\nmarkers = "reach.trc"\nt0 = 0.0\n'
                   't1 = 0.2\n')
    work = tasks(read_study(_write(folder, text)).trials, tmp_path, force=False)
    assert [work[k]["trial"] for k in longest_first(work)] == ["a", "b", "d", "c"]
    costs = [estimated_cost(w["steps"]) for w in work]
    assert costs[0] == pytest.approx(costs[1]) and costs[0] > costs[3] > costs[2] > 0


def test_a_larger_model_costs_more_by_its_coordinates(tmp_path):
    """Trials that differ only in their model's size: the cost scales with its number of
    coordinates (6 of the gait model's 23 here), so the big model's trials go first."""
    small, big = tmp_path / "pelvis.osim", tmp_path / "full.osim"
    small.write_text("".join(f'<Coordinate name="q{k}"/>' for k in range(6)))
    big.write_text("".join(f'<Coordinate name="q{k}"/>' for k in range(23)))
    steps = {path: [{"name": "ik", "argv": ["--model", str(path), "--t0", "0", "--t1", "1"]}]
             for path in (small, big, tmp_path / "missing.osim")}
    costs = {path.name: estimated_cost(s) for path, s in steps.items()}
    assert costs["pelvis.osim"] == pytest.approx(costs["full.osim"] * 6 / 23)
    assert costs["missing.osim"] == pytest.approx(costs["full.osim"])  # unknown: full size
    work = [{"steps": steps[small]}, {"steps": steps[big]}]
    assert longest_first(work) == [1, 0]


def test_a_worker_imports_neither_the_runner_nor_the_study_reader(loaded_modules):
    """``tsmc.batch`` loads its public names on first access (a fresh interpreter)."""
    assert loaded_modules("import tsmc.batch.worker",
                          ("tsmc.batch.runner", "tsmc.batch.study")) == []
