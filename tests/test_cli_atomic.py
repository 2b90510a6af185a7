"""Every command writes its outputs all or none: a failure, SIGINT or SIGTERM at any write
leaves the output folder as it was (no new file, no temporary, replaced files back)."""

from __future__ import annotations

import builtins
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_osim_convert import synthetic_osim
from tsmc.cli import main as cli_main

import tsmc.pipelines.analyze as analyze_pipeline
import tsmc.pipelines.cmc as cmc_pipeline
import tsmc.pipelines.ik as ik_pipeline
from tsmc.io import atomic
from tsmc.io.atomic import OutputSet, atomic_text, output_set

REPO = Path(__file__).resolve().parents[1]
MODEL = str(REPO / "models" / "arm26.xml")
TRC = str(REPO / "examples" / "data" / "arm26_reach.trc")
GOALS = str(REPO / "examples" / "data" / "arm26_reach_goals.sto")
SWING = str(REPO / "examples" / "data" / "arm26_swing_rk4.mot")
SWING_2 = str(REPO / "examples" / "data" / "arm26_swing_implicit.mot")
PYTHON = sys.executable


def _argv(command: str, out: Path, inputs: Path) -> list[str]:
    """A ``tsmc`` command line writing every output it has into ``out``."""
    return {
        "ik": ["ik", TRC, "--model", MODEL, "-o", str(out), "--quiet",
               "--json", str(out / "run.json")],
        "cmc": ["cmc", GOALS, "--model", MODEL, "-o", str(out), "--quiet", "--t1", "0.2",
                "--json", str(out / "run.json")],
        "analyze": ["analyze", MODEL, "--coordinates", SWING, "-o", str(out)],
        "compare": ["compare", SWING, SWING_2, "--output", str(out / "diff.sto"),
                    "--json", str(out / "diff.json")],
        "convert": ["convert", str(inputs / "leg.osim"), "-o", str(out / "leg.xml")],
        "inspect": ["inspect", MODEL, "--json", str(out / "model.json")],
    }[command]


COMMANDS = ("ik", "cmc", "analyze", "compare", "convert", "inspect")


@pytest.fixture
def inputs(tmp_path) -> Path:
    folder = tmp_path / "inputs"
    folder.mkdir()
    (folder / "leg.osim").write_text(synthetic_osim(nonlinear=False))
    return folder


@pytest.fixture
def computed_once(monkeypatch):
    """The numerical part of ik, cmc and analyze runs once per test; the writes every time."""
    for module, name in ((ik_pipeline, "run_ik"), (cmc_pipeline, "run_cmc"),
                         (analyze_pipeline, "run_analyze")):
        real = getattr(module, name)
        cache: list = []

        def once(*args, _real=real, _cache=cache, **kwargs):
            if not _cache:
                _cache.append(_real(*args, **kwargs))
            return _cache[0]

        monkeypatch.setattr(module, name, once)


def _snapshot(folder: Path) -> dict[str, bytes] | None:
    """Every file under ``folder`` (hidden ones included) with its bytes; None if absent."""
    if not folder.exists():
        return None
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else b"<dir>"
            for p in sorted(folder.rglob("*"))}


def _failing(monkeypatch, *, step: str, at: int, action) -> list[int]:
    """Make the ``at``-th staging (``step='stage'``) or publishing rename
    (``step='publish'``) call ``action()``; returns the running count of such steps."""
    count = [0]
    if step == "publish":
        real = os.replace

        def replace(src, dst):
            if Path(src).parent.name == "new":  # staged file -> its destination
                count[0] += 1
                if count[0] == at:
                    action()
            return real(src, dst)

        monkeypatch.setattr(atomic.os, "replace", replace)
    else:
        real_stage = OutputSet.stage

        def stage(self, target):
            count[0] += 1
            if count[0] == at:
                action()
            return real_stage(self, target)

        monkeypatch.setattr(OutputSet, "stage", stage)
    return count


def _raise(error: BaseException):
    def action():
        raise error
    return action


def _sigterm():
    os.kill(os.getpid(), signal.SIGTERM)


def _run(argv: list[str], capsys) -> tuple[int, str]:
    code = cli_main.main(argv)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("command", COMMANDS)
def test_a_failure_or_interrupt_at_any_write_leaves_the_folder_as_it_was(
    command, tmp_path, inputs, computed_once, monkeypatch, capsys
):
    previous = tmp_path / "previous"
    with monkeypatch.context() as m:
        counted = _failing(m, step="publish", at=0, action=lambda: None)
        assert _run(_argv(command, previous, inputs), capsys)[0] == 0
    writes = counted[0]
    assert writes >= 1
    before = _snapshot(previous)
    assert not any(name.startswith(".") for name in before)
    cases = [
        # (step, action, expected exit code, expected message)
        ("publish", _raise(KeyboardInterrupt()), 130, "tsmc: interrupted\n"),
        ("publish", _raise(OSError(28, "No space left on device")), 1, "internal error"),
        ("publish", _sigterm, 143, "tsmc: interrupted\n"),
        ("stage", _raise(KeyboardInterrupt()), 130, "tsmc: interrupted\n"),
        ("stage", _sigterm, 143, "tsmc: interrupted\n"),
    ]
    for at in range(1, writes + 1):
        for step, action, code, message in cases:
            for out in (previous, tmp_path / f"new_{at}"):
                with monkeypatch.context() as m:
                    _failing(m, step=step, at=at, action=action)
                    got, err = _run(_argv(command, out, inputs), capsys)
                where = f"{command}: {step} {at}/{writes} into {out.name}"
                assert got == code, where
                assert err == message if message.endswith("\n") else message in err, where
                if out == previous:
                    assert _snapshot(previous) == before, where
                else:
                    assert not out.exists(), where
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    # a run that succeeds replaces the previous run's files, leaving nothing else
    assert _run(_argv(command, previous, inputs), capsys)[0] == 0
    assert set(_snapshot(previous)) == set(before)


def test_nested_sets_publish_once_at_the_end(tmp_path):
    with output_set() as outer:
        with atomic_text(tmp_path / "a.txt") as handle:
            handle.write("a")
        with output_set() as inner:
            assert inner is outer
            with atomic_text(tmp_path / "b.txt") as handle:
                handle.write("b")
        assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def test_a_writer_that_fails_is_not_published(tmp_path):
    with output_set():
        with pytest.raises(ValueError), atomic_text(tmp_path / "half.txt") as handle:
            handle.write("half")
            raise ValueError("caught by its caller")
        with atomic_text(tmp_path / "whole.txt") as handle:
            handle.write("whole")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["whole.txt"]


def test_interrupt_during_start_up_prints_no_traceback(monkeypatch, capsys):
    real = builtins.__import__

    def importing(name, *args, **kwargs):
        if name == "numpy":
            raise KeyboardInterrupt
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", importing)
    assert cli_main.main(["inspect"]) == 130
    assert capsys.readouterr().err == "tsmc: interrupted\n"


def _default_sigint() -> None:
    """In the child before exec: SIGINT's default action, as in a terminal. (A background
    job of a non-interactive shell, such as a test run started with ``&``, ignores SIGINT,
    and its children inherit that.)"""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_real_sigint_during_start_up_prints_no_traceback(data_dir, tmp_path):
    """SIGINT as soon as the entry point's module is imported (``-X importtime`` reports
    it on stderr), while ``main`` loads the numerical libraries and converts a model.

    The child inspects gait2354's ``.osim`` with an empty model cache, so that after the
    import it still has a second or more of work (the conversion) during which the
    interrupt lands. The interrupt still races the child: on a starved machine it can
    arrive after ``inspect`` has finished (exit 0, the summary on stdout). Such an attempt
    proves nothing either way, so up to three are made; at least one must be interrupted,
    and the interrupted one must end with the one line and no traceback."""
    model = data_dir / "gait2354" / "subject01_simbody.osim"
    code = ("import sys; from tsmc.cli.main import main; "
            f"sys.exit(main(['inspect', {str(model)!r}]))")
    interrupted = 0
    for attempt in range(3):
        env = {**os.environ, "TSMC_CACHE_DIR": str(tmp_path / f"cache{attempt}")}
        process = subprocess.Popen([PYTHON, "-X", "importtime", "-c", code], cwd=tmp_path,
                                   env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                   text=True, preexec_fn=_default_sigint)
        lines = []
        for line in process.stderr:
            lines.append(line)
            if line.rstrip().endswith(" tsmc.cli.main"):
                process.send_signal(signal.SIGINT)
                break
        out, err = process.communicate(timeout=120)
        err = "".join(line for line in [*lines, *err.splitlines(True)]
                      if not line.startswith("import time:"))
        if process.returncode == 0 and err == "" and out:
            continue  # the interrupt came after the command had finished
        # 130 from main, or killed by SIGINT (what a shell reports as 130) when the
        # interrupt arrives before main's first line
        assert process.returncode in (130, -signal.SIGINT)
        assert (err, out) == ("tsmc: interrupted\n", "")
        interrupted += 1
        break
    assert interrupted == 1


def test_real_sigterm_during_a_gait_cmc_leaves_nothing(data_dir, tmp_path):
    """SIGTERM once the CMC pipeline is imported (``-X importtime`` reports it; ``main``
    imports it after installing its handler), then 0.5 s into the run."""
    gait = data_dir / "gait2354"
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("earlier file")
    argv = [
        "cmc",
        str(gait / "reference" / "ResultsRRA" / "subject01_walk1_RRA_Kinematics_q.sto"),
        "--model", str(gait / "subject01_simbody_adjusted.osim"),
        "--tasks", str(gait / "gait2354_CMC_Tasks.xml"),
        "--actuators", str(gait / "gait2354_CMC_Actuators.xml"),
        "--external-loads", str(gait / "subject01_walk1_grf.xml"),
        "-o", str(out), "--quiet",
    ]
    code = f"import sys; from tsmc.cli.main import main; sys.exit(main({argv!r}))"
    process = subprocess.Popen([PYTHON, "-X", "importtime", "-c", code], cwd=tmp_path,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in process.stderr:
        if line.rstrip().endswith(" tsmc.pipelines.cmc"):
            break
    time.sleep(0.5)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    err = "".join(line for line in err.splitlines(True) if not line.startswith("import time:"))
    assert (process.returncode, err) == (143, "tsmc: interrupted\n")
    assert _snapshot(out) == {"keep.txt": b"earlier file"}


class _Stop(BaseException):
    pass


def _stop(signum, frame):
    raise _Stop


@pytest.mark.parametrize("where", ["tempfile.mkdtemp", "shutil.rmtree"])
def test_a_signal_while_a_staging_folder_is_made_or_removed_leaves_none(
        where, tmp_path, monkeypatch):
    # SIGTERM lands just after the staging folder exists (mkdtemp) or just before it goes
    # (rmtree): held, it is delivered once the folder is recorded or removed
    module, name = where.split(".")
    real = getattr(getattr(atomic, module), name)

    def signalled(*args, **kwargs):
        if name == "rmtree":
            os.kill(os.getpid(), signal.SIGTERM)
        result = real(*args, **kwargs)
        if name == "mkdtemp":
            os.kill(os.getpid(), signal.SIGTERM)
        return result

    monkeypatch.setattr(getattr(atomic, module), name, signalled)
    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        with pytest.raises(_Stop):
            with atomic_text(tmp_path / "out" / "a.txt") as handle:
                handle.write("a")
                if name == "rmtree":
                    raise ValueError("a writer that fails: its set is discarded")
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert not (tmp_path / "out").exists()
    assert list(tmp_path.iterdir()) == []
