"""``tsmc batch`` runs: local workers and a Dask ``LocalCluster`` give the same files, a broken
trial or a dead worker fails only its own trial, a killed run resumes with only the unfinished
steps, and each step writes what its single command writes."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tsmc.cli.main import main

import tsmc.batch
from tsmc.batch.manifest import MANIFEST_FOLDER
from tsmc.io.atomic import STAGING_PREFIX

REPO_ROOT = Path(__file__).resolve().parents[1]
TIMINGS = re.compile(r"\d+\.\d+ s\b")
"""A wall time in a report line: such lines differ from run to run."""
CLI = ("import sys; from tsmc.cli.main import main; sys.exit(main(sys.argv[1:]))",)

STUDY = """\
[defaults]
steps = ["ik", "cmc"]
ik = { method = "opt" }

[[subject]]
name = "arm"
model = "arm26.xml"

[[subject.trial]]
name = "reach"
markers = "reach.trc"

[[subject.trial]]
name = "broken"
markers = "broken.trc"

[[subject]]
name = "arm_b"
model = "arm26.xml"
steps = ["ik"]

[[subject.trial]]
name = "reach_tsdik"
markers = "reach.trc"
ik = { method = "tsdik" }
"""


def _study_folder(root: Path, text: str = STUDY) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    shutil.copy(REPO_ROOT / "models" / "arm26.xml", root / "arm26.xml")
    trc = (REPO_ROOT / "examples" / "data" / "arm26_reach.trc").read_text()
    (root / "reach.trc").write_text(trc)
    lines = trc.splitlines()
    (root / "broken.trc").write_text("\n".join([*lines[:6], "1\t0.0\tnot-a-number"]) + "\n")
    (root / "study.toml").write_text(text)
    return root / "study.toml"


def _comparable(out: Path) -> dict[str, object]:
    """Every output file below ``out`` but the manifest and the logs: storage files as
    bytes, summaries without their wall times and with ``out`` replaced, reports without
    their timing lines."""
    found: dict[str, object] = {}
    for path in sorted(out.rglob("*")):
        relative = path.relative_to(out)
        if not path.is_file() or relative.parts[0] == ".tsmc" or path.suffix == ".log":
            continue
        if relative.parts[0].startswith("study_"):
            continue  # the study table: compared by its rows
        if path.suffix == ".json":
            data = json.loads(path.read_text().replace(str(out), "OUT"))
            for key in ("wall_s", "timings_s"):
                data.pop(key, None)
            found[str(relative)] = data
        elif path.suffix == ".md":
            text = path.read_text().replace(str(out), "OUT")
            found[str(relative)] = [line for line in text.splitlines()
                                    if not TIMINGS.search(line)]
        else:
            found[str(relative)] = path.read_bytes()
    return found


def _same_files(out: Path, single: Path) -> dict[str, object]:
    """Assert that the batch folder ``out`` holds exactly the files of the single commands'
    folder ``single``, equal (:func:`_comparable`); return the single commands' files."""
    batch_files, single_files = _comparable(out), _comparable(single)
    assert sorted(batch_files) == sorted(single_files)
    for name, value in single_files.items():
        assert batch_files[name] == value, name
    return single_files


def _statuses(out: Path) -> dict[tuple[str, str, str], str]:
    rows = json.loads((out / "study_summary.json").read_text())
    return {(r["subject"], r["trial"], r["step"]): r["status"] for r in rows}


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The study run by the CLI on 2 local workers."""
    root = tmp_path_factory.mktemp("batch")
    study = _study_folder(root / "study")
    out = root / "out"
    code = main(["batch", str(study), "-o", str(out), "--jobs", "2", "--quiet"])
    return study, out, code


def test_a_broken_trial_fails_alone_with_a_reason_and_a_log(local_run):
    study, out, code = local_run
    assert code == 1
    assert _statuses(out) == {
        ("arm", "reach", "ik"): "ok", ("arm", "reach", "cmc"): "ok",
        ("arm", "broken", "ik"): "failed", ("arm", "broken", "cmc"): "failed",
        ("arm_b", "reach_tsdik", "ik"): "ok"}
    rows = {(r["trial"], r["step"]): r for r in
            json.loads((out / "study_summary.json").read_text())}
    reason = rows[("broken", "ik")]["reason"]
    assert "broken.trc" in reason and "\n" not in reason
    assert rows[("broken", "cmc")]["reason"] == "not run: step ik failed"
    log = (out / rows[("broken", "ik")]["log"]).read_text()
    assert "status: failed" in log and "Traceback (most recent call last)" in log
    assert not (out / "arm" / "broken" / "ik").exists()  # nothing half-written
    ok = rows[("reach", "ik")]
    assert 0.0 < ok["marker_rms_mean_m"] <= ok["marker_rms_max_m"] < 0.01
    assert rows[("reach", "cmc")]["so_failures"] == 0
    csv_header = (out / "study_summary.csv").read_text().splitlines()[0].split(",")
    assert csv_header[:4] == ["subject", "trial", "step", "status"]
    report = (out / "study_report.md").read_text()
    assert report.index("## Failures") < report.index("## ik, worst")


def test_the_local_pool_and_a_dask_local_cluster_write_the_same_files(local_run, tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is not "
                                      "installed (pip install 'tsmc[distributed]')")
    study, out, _ = local_run
    dask_out = tmp_path / "dask"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        result = tsmc.batch.run(study, dask_out, client)
    assert result.failed == 2
    assert _statuses(dask_out) == _statuses(out)
    local, remote = _comparable(out), _comparable(dask_out)
    assert sorted(local) == sorted(remote)
    assert any(name.endswith("_states.sto") for name in local)
    for name in local:
        assert local[name] == remote[name], name


def _copies(local_run, tmp_path: Path) -> tuple[Path, Path]:
    """Copies of the study's folder and of its outputs (manifest keys hash contents, so the
    copied outputs are up to date for the copied study)."""
    study, out, _ = local_run
    shutil.copytree(study.parent, tmp_path / "study")
    shutil.copytree(out, tmp_path / "out")
    return tmp_path / "study" / study.name, tmp_path / "out"


def test_a_rerun_skips_what_is_up_to_date_and_reruns_what_changed(local_run, tmp_path):
    study, copy = _copies(local_run, tmp_path)
    result = tsmc.batch.run(study, copy, jobs=2)
    statuses = {(r["trial"], r["step"]): r["status"] for r in result.rows}
    assert statuses == {("reach", "ik"): "skipped", ("reach", "cmc"): "skipped",
                        ("broken", "ik"): "failed", ("broken", "cmc"): "failed",
                        ("reach_tsdik", "ik"): "skipped"}
    skipped = next(r for r in result.rows if r["trial"] == "reach" and r["step"] == "ik")
    assert skipped["marker_rms_max_m"] is not None  # the values of the run that made it
    # a changed option reruns its step only; --force reruns everything
    study.write_text(study.read_text().replace('ik = { method = "tsdik" }',
                                               'ik = { method = "tsdik", filter = 5 }'))
    result = tsmc.batch.run(study, copy, jobs=2)
    statuses = {(r["trial"], r["step"]): r["status"] for r in result.rows}
    assert statuses[("reach_tsdik", "ik")] == "ok"
    assert statuses[("reach", "ik")] == statuses[("reach", "cmc")] == "skipped"
    result = tsmc.batch.run(study, copy, jobs=2, force=True, shard=(2, 2))
    assert {(r["trial"], r["step"], r["status"]) for r in result.rows} == {
        ("broken", "ik", "failed"), ("broken", "cmc", "failed")}
    assert result.tables["csv"].name == "study_summary.shard2of2.csv"


def test_a_changed_input_file_reruns_the_steps_that_read_it(local_run, tmp_path):
    study, copy = _copies(local_run, tmp_path)
    model = study.parent / "arm26.xml"
    model.write_text(model.read_text() + "\n<!-- the same model, other bytes -->\n")
    result = tsmc.batch.run(study, copy, jobs=2)
    assert {r["status"] for r in result.rows if r["trial"] != "broken"} == {"ok"}


def _batch_process(study: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ)
    return subprocess.Popen([sys.executable, "-c", *CLI, "batch", str(study), "-o",
                             str(out), "--quiet", *extra], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(condition, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _entries(out: Path) -> set[tuple[str, ...]]:
    """The manifest's entries, read while a worker may be making and removing staging
    folders (``os.walk`` skips a folder that vanishes under it; ``rglob`` raises)."""
    folder = out / MANIFEST_FOLDER
    return {(Path(root) / name).relative_to(folder).with_suffix("").parts
            for root, dirs, files in os.walk(folder)
            if STAGING_PREFIX not in root for name in files if name.endswith(".json")}


def _staging_folders(out: Path) -> list[Path]:
    """The staging folders below ``out`` (read as :func:`_entries` reads)."""
    return [Path(root) / name for root, dirs, _ in os.walk(out) for name in dirs
            if name.startswith(STAGING_PREFIX)]


KILL_STUDY = """\
[defaults]
steps = ["ik"]
ik = { method = "opt" }
[[subject]]
name = "arm"
model = "arm26.xml"
""" + "".join(f'[[subject.trial]]\nname = "t{k}"\nmarkers = "reach.trc"\n' for k in range(4))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_run_resumes_with_only_the_unfinished_steps(tmp_path, sig):
    study = _study_folder(tmp_path / "study", KILL_STUDY)
    out = tmp_path / "out"
    process = _batch_process(study, out, "--jobs", "1")
    _wait_for(lambda: _entries(out) or process.poll() is not None)
    process.send_signal(sig)
    process.communicate(timeout=60)
    assert process.returncode == (143 if sig == signal.SIGTERM else -signal.SIGKILL)
    # the worker ends when its batch does, rolling back the step it was writing
    _wait_for(lambda: not _staging_folders(out))
    time.sleep(0.5)
    done = _entries(out)
    assert done and len(done) < 4
    for subject, trial, step in done:  # every finished step is complete
        entry = json.loads((out / MANIFEST_FOLDER / subject / trial / f"{step}.json"
                            ).read_text())
        assert sorted(os.listdir(out / subject / trial / step)) == sorted(entry["outputs"])
    for folder in (out / "arm").iterdir():  # an unfinished step left no file
        if ("arm", folder.name, "ik") not in done:
            assert not (folder / "ik").exists() or not os.listdir(folder / "ik")
    assert not (out / "study_summary.csv").exists()
    result = tsmc.batch.run(study, out, jobs=2)
    statuses = {("arm", r["trial"], r["step"]): r["status"] for r in result.rows}
    assert {k for k, s in statuses.items() if s == "skipped"} == done
    assert {k for k, s in statuses.items() if s == "ok"} == set(statuses) - done


def test_a_step_stopped_before_its_entry_is_written_leaves_no_outputs(tmp_path,
                                                                      monkeypatch):
    """SIGTERM between publishing a step's outputs and writing its manifest entry: the
    published outputs go, as they would not be recorded as finished."""
    import tsmc.batch.worker as worker
    from tsmc.batch.runner import tasks

    study = tsmc.batch.read_study(_study_folder(tmp_path / "study", KILL_STUDY))
    task = tasks(study.trials[:1], tmp_path / "out", force=False)[0]

    def stopped(*args, **kwargs):
        raise worker.Terminated

    monkeypatch.setattr(worker, "write_entry", stopped)
    with pytest.raises(worker.Terminated):
        worker.run_trial(task)
    trial = tmp_path / "out" / "arm" / "t0"
    assert not (trial / "ik").exists() and not _entries(tmp_path / "out")
    monkeypatch.undo()
    assert [r["status"] for r in worker.run_trial(task)] == ["ok"]
    assert os.listdir(trial / "ik") and _entries(tmp_path / "out") == {("arm", "t0", "ik")}


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    try:
        return [int(p) for p in path.read_text().split()]
    except OSError:
        return []


@pytest.mark.skipif(not Path(f"/proc/{os.getpid()}/task/{os.getpid()}/children").exists(),
                    reason="finds the workers by /proc/PID/task/PID/children (Linux)")
def test_a_dead_worker_fails_its_trial_and_the_rest_finish(tmp_path):
    study = _study_folder(tmp_path / "study", KILL_STUDY)
    out = tmp_path / "out"
    process = _batch_process(study, out, "--jobs", "2")
    _wait_for(lambda: _children(process.pid) or process.poll() is not None)
    os.kill(_children(process.pid)[0], signal.SIGKILL)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 1, err
    rows = json.loads((out / "study_summary.json").read_text())
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 1 and failed[0]["reason"].startswith(
        "worker died: killed by SIGKILL"), failed
    assert sum(r["status"] == "ok" for r in rows) == 3


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (reaped or a zombie)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not Path(f"/proc/{os.getpid()}/stat").exists(),
                    reason="tells a worker's end by /proc/PID/stat (Linux)")
def test_kept_workers_serve_run_after_run_and_write_what_fresh_workers_write(local_run,
                                                                             tmp_path):
    study, out, _ = local_run
    with tsmc.batch.LocalWorkers(2) as workers:
        with pytest.raises(ValueError, match="at most one"):
            tsmc.batch.run(study, tmp_path / "no", jobs=2, workers=workers)
        results = [tsmc.batch.run(study, tmp_path / "a", workers=workers)]
        pids = workers.pids
        assert len(pids) == 2
        results.append(tsmc.batch.run(study, tmp_path / "b", workers=workers))
        assert sorted(workers.pids) == sorted(pids)  # the same processes
        os.kill(pids[0], signal.SIGKILL)  # a worker that dies between runs is replaced
        _wait_for(lambda: _gone(pids[0]))
        results.append(tsmc.batch.run(study, tmp_path / "c", workers=workers))
        assert len(workers.pids) == 2 and pids[0] not in workers.pids
    assert all(_gone(pid) for pid in pids)
    for result, name in zip(results, "abc", strict=True):
        assert result.failed == 2  # the broken trial only
        assert _statuses(tmp_path / name) == _statuses(out)
        _same_files(tmp_path / name, out)


def test_a_run_interrupted_on_kept_workers_rolls_back_and_they_serve_the_next(tmp_path):
    study = _study_folder(tmp_path / "study", KILL_STUDY)
    out = tmp_path / "out"

    def interrupt(done: int, total: int, elapsed: float) -> None:
        if done:
            raise KeyboardInterrupt

    with tsmc.batch.LocalWorkers(2) as workers:
        with pytest.raises(KeyboardInterrupt):
            tsmc.batch.run(study, out, workers=workers, progress=interrupt)
        assert not _staging_folders(out)  # the workers holding a step rolled it back
        done = _entries(out)
        assert 1 <= len(done) <= 3  # the fourth trial was never handed out
        for subject, trial, step in done:
            entry = json.loads((out / MANIFEST_FOLDER / subject / trial / f"{step}.json"
                                ).read_text())
            assert sorted(os.listdir(out / subject / trial / step)) == sorted(
                entry["outputs"])
        result = tsmc.batch.run(study, out, workers=workers)
    statuses = {("arm", r["trial"], r["step"]): r["status"] for r in result.rows}
    assert {k for k, s in statuses.items() if s == "skipped"} == done
    assert {k for k, s in statuses.items() if s == "ok"} == set(statuses) - done


def test_each_step_writes_what_its_single_command_writes(data_dir, tmp_path):
    gait = data_dir / "gait2354"
    study = tmp_path / "walk1.toml"
    study.write_text(f"""\
[defaults]
steps = ["ik", "cmc"]
cmc = {{ actuators = "{gait}/gait2354_CMC_Actuators.xml" }}
[[subject]]
name = "subject01"
model = "{gait}/subject01_simbody.osim"
ik_setup = "{gait}/subject01_Setup_IK.xml"
[[subject.trial]]
name = "walk1"
markers = "{gait}/subject01_walk1.trc"
external_loads = "{gait}/subject01_walk1_grf.xml"
cmc = {{ t0 = 0.9, t1 = 1.0 }}
""")
    out = tmp_path / "batch"
    assert main(["batch", str(study), "-o", str(out), "--jobs", "1", "--quiet"]) == 0
    single = tmp_path / "single"
    ik = single / "subject01" / "walk1" / "ik"
    assert main(["ik", str(gait / "subject01_walk1.trc"), "--model",
                 str(gait / "subject01_simbody.osim"), "--setup",
                 str(gait / "subject01_Setup_IK.xml"), "-o", str(ik), "--quiet"]) == 0
    assert main(["cmc", str(ik / "subject01_walk1_goals.sto"), "--model",
                 str(gait / "subject01_simbody.osim"), "--external-loads",
                 str(gait / "subject01_walk1_grf.xml"), "--actuators",
                 str(gait / "gait2354_CMC_Actuators.xml"), "--t0", "0.9", "--t1", "1.0",
                 "-o", str(single / "subject01" / "walk1" / "cmc"), "--quiet"]) == 0
    single_files = _same_files(out, single)
    assert any(name.endswith("_controls.sto") for name in single_files)
    log = (out / "subject01" / "walk1" / "cmc.log").read_text().splitlines()[0]
    assert log.startswith("tsmc cmc ") and "--t0 0.9" in log


def test_rra_id_and_so_steps_chain_as_their_commands_do(data_dir, tmp_path):
    """ik -> rra -> cmc, id and so: cmc, id and so run on RRA's adjusted kinematics and
    adjusted model, each step's files as its single command writes them."""
    gait = data_dir / "gait2354"
    acts, loads = gait / "gait2354_CMC_Actuators.xml", gait / "subject01_walk1_grf.xml"
    study = tmp_path / "walk1.toml"
    study.write_text(f"""\
[defaults]
steps = ["ik", "rra", "cmc", "id", "so"]
rra = {{ setup = "{gait}/subject01_Setup_RRA.xml" }}
cmc = {{ tasks = "{gait}/gait2354_CMC_Tasks.xml", actuators = "{acts}", t0 = 0.9, t1 = 1.0 }}
id = {{ t0 = 0.9, t1 = 1.0 }}
so = {{ actuators = "{acts}", t0 = 0.9, t1 = 1.0 }}
[[subject]]
name = "subject01"
model = "{gait}/subject01_simbody.osim"
ik_setup = "{gait}/subject01_Setup_IK.xml"
[[subject.trial]]
name = "walk1"
markers = "{gait}/subject01_walk1.trc"
external_loads = "{loads}"
""")
    out = tmp_path / "batch"
    assert main(["batch", str(study), "-o", str(out), "--jobs", "1", "--quiet"]) == 0
    single = tmp_path / "single" / "subject01" / "walk1"
    model = gait / "subject01_simbody.osim"
    assert main(["ik", str(gait / "subject01_walk1.trc"), "--model", str(model), "--setup",
                 str(gait / "subject01_Setup_IK.xml"), "-o", str(single / "ik"),
                 "--quiet"]) == 0
    assert main(["rra", str(single / "ik" / "subject01_walk1_ik.mot"), "--model", str(model),
                 "--setup", str(gait / "subject01_Setup_RRA.xml"), "--external-loads",
                 str(loads), "-o", str(single / "rra"), "--quiet"]) == 0
    kinematics = single / "rra" / "subject01_walk1_ik_rra_kinematics_q.sto"
    adjusted = single / "rra" / "subject01_walk1_ik_adjusted_model.osim"
    window = ["--t0", "0.9", "--t1", "1.0", "--external-loads", str(loads), "--quiet"]
    assert main(["cmc", str(kinematics), "--model", str(adjusted), "--tasks",
                 str(gait / "gait2354_CMC_Tasks.xml"), "--actuators", str(acts), *window,
                 "-o", str(single / "cmc")]) == 0
    assert main(["id", str(kinematics), "--model", str(adjusted), *window,
                 "-o", str(single / "id")]) == 0
    assert main(["so", str(kinematics), "--model", str(adjusted), "--actuators", str(acts),
                 *window, "-o", str(single / "so")]) == 0
    single_files = _same_files(out, tmp_path / "single")
    for name in ("cmc/subject01_walk1_ik_rra_kinematics_q_controls.sto",
                 "id/subject01_walk1_ik_rra_kinematics_q_inverse_dynamics.sto",
                 "so/subject01_walk1_ik_rra_kinematics_q_StaticOptimization_activation.sto"):
        assert f"subject01/walk1/{name}" in single_files, sorted(single_files)
    for step in ("cmc", "id", "so"):
        log = (out / "subject01" / "walk1" / f"{step}.log").read_text().splitlines()[0]
        assert f"--model {out}/subject01/walk1/rra/subject01_walk1_ik_adjusted_model.osim" \
            in log, log


def test_a_c3d_step_feeds_its_external_loads_to_the_steps_after_it(data_dir, tmp_path):
    """c3d -> id: id reads the trial's motion with the ExternalLoads that the c3d step
    wrote (no external_loads in the study), each step's files as its single command's."""
    pytest.importorskip("ezc3d")
    c3d, gait = data_dir / "c3d" / "walking2.c3d", data_dir / "gait2354"
    motion, model = gait / "reference" / "subject01_walk1_ik.mot", gait / "subject01_simbody.osim"
    study = tmp_path / "c3d.toml"
    study.write_text(f"""\
[defaults]
steps = ["c3d", "id"]
c3d = {{ rotate = "x:-90" }}
id = {{ t0 = 0.9, t1 = 1.0 }}
[[subject]]
name = "s"
model = "{model}"
[[subject.trial]]
name = "walking2"
markers = "{c3d}"
motion = "{motion}"
""")
    out = tmp_path / "batch"
    assert main(["batch", str(study), "-o", str(out), "--jobs", "1", "--quiet"]) == 0
    single = tmp_path / "single" / "s" / "walking2"
    assert main(["c3d", str(c3d), "--rotate", "x:-90", "-o", str(single / "c3d"),
                 "--quiet"]) == 0
    assert main(["id", str(motion), "--model", str(model), "--t0", "0.9", "--t1", "1.0",
                 "--external-loads", str(single / "c3d" / "walking2_grf.xml"),
                 "-o", str(single / "id"), "--quiet"]) == 0
    assert "s/walking2/c3d/walking2.trc" in _same_files(out, tmp_path / "single")
    log = (out / "s" / "walking2" / "id.log").read_text().splitlines()[0]
    assert f"--external-loads {out}/s/walking2/c3d/walking2_grf.xml" in log, log


def test_a_subject_scales_once_and_its_trials_take_the_scaled_model(data_dir, tmp_path):
    """scale_setup: the subject's model is scaled before its trials, whose ik runs on the
    scaled model's MJCF as after `tsmc scale`; the scale step's files are the command's."""
    gait = data_dir / "gait2354"
    setup = gait / "subject01_Setup_Scale.xml"
    study = tmp_path / "scaled.toml"
    study.write_text(f"""\
[defaults]
steps = ["ik"]
ik = {{ t0 = 0.5, t1 = 0.7 }}
[[subject]]
name = "subject01"
scale_setup = "{setup}"
ik_setup = "{gait}/subject01_Setup_IK.xml"
[[subject.trial]]
name = "walk1"
markers = "{gait}/subject01_walk1.trc"
""")
    out = tmp_path / "batch"
    assert main(["batch", str(study), "-o", str(out), "--jobs", "2", "--quiet"]) == 0
    single = tmp_path / "single" / "subject01"
    assert main(["scale", "--setup", str(setup), "-o", str(single / "scale"), "--quiet"]) == 0
    assert main(["ik", str(gait / "subject01_walk1.trc"), "--model",
                 str(single / "scale" / "subject01_simbody.xml"), "--setup",
                 str(gait / "subject01_Setup_IK.xml"), "--t0", "0.5", "--t1", "0.7",
                 "-o", str(single / "walk1" / "ik"), "--quiet"]) == 0
    _same_files(out, tmp_path / "single")
    rows = json.loads((out / "study_summary.json").read_text())
    assert [(r["trial"], r["step"], r["status"]) for r in rows] == [
        ("", "scale", "ok"), ("walk1", "ik", "ok")]
    # the static pose's marker errors before placement (the generic markers on the scaled
    # model): centimetres, not the metres of a wrong model or units
    assert 0 < rows[0]["marker_rms_mean_m"] < rows[0]["marker_rms_max_m"] < 0.15
    log = (out / "subject01" / "walk1" / "ik.log").read_text().splitlines()[0]
    assert f"--model {out}/subject01/scale/subject01_simbody.xml" in log, log
    assert (out / "subject01" / "scale.log").read_text().startswith(
        f"tsmc scale --setup {setup} -o {out}/subject01/scale")


def test_the_cli_prints_the_counts_and_draws_no_bar_off_a_terminal(local_run, tmp_path,
                                                                    capsys):
    study, copy = _copies(local_run, tmp_path)
    assert main(["batch", str(study), "-o", str(copy), "--jobs", "1"]) == 1
    captured = capsys.readouterr()
    assert "batch: 5 trial steps, 0 ok, 2 failed, 3 skipped (up to date)" in captured.out
    assert f"wrote {copy / 'study_summary.csv'}" in captured.out
    assert "failed: arm/broken/ik: " in captured.err and "batch [" not in captured.err


def test_the_progress_bar_shows_the_steps_and_an_eta(capsys):
    from tsmc.cli.batch import ProgressBar

    bar = ProgressBar()
    bar(0, 4, 0.5)
    bar(1, 4, 30.0)
    bar(4, 4, 100.0)
    err = capsys.readouterr().err
    assert err.startswith("\rbatch [" + "." * 30 + "]    0/4 trial steps  0:00 elapsed, ETA -:--")
    assert "   1/4 trial steps  0:30 elapsed, ETA 1:30" in err
    assert err.endswith("   4/4 trial steps  1:40 elapsed, ETA 0:00\n")
