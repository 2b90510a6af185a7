"""Fuzz tsmc's readers with generated and mutated files (a benchmark, not a CI test).

Each reader gets ``--count`` inputs (default 10,000), made from real seed files by random
mutations (spans deleted, duplicated or swapped, bytes and characters inserted, numbers
replaced by NaN, infinity, 1e400, empty fields or words, lines dropped or repeated,
truncation) or generated from scratch (random headers and tables). The readers are called
in-process. A finding is:

* any exception that is not a :class:`tsmc.errors.TsmcError`, or one whose message has
  more than one line;
* a read that takes longer than 5 s (a hang; stopped by ``SIGALRM``).

Then ``--cli`` inputs per reader go through the command line in-process
(:func:`tsmc.cli.main.main`): a failing command must leave no output and no temporary file
behind (no partial output).

    nice python examples/benchmarks/fuzz.py [--count N] [--cli N] [--seed S] [--only NAME]

Needs the reference data (``../shared/data`` or ``$TSMC_SHARED_DATA``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import os
import random
import re
import shutil
import signal
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("TSMC_SHARED_DATA", REPO.parent / "shared" / "data"))
GAIT = DATA / "gait2354"
HANG_SECONDS = 5.0
SPECIAL = ["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e400", "-1e400", "1e300",
           "1e-320", "0", "-0", "", " ", "x", "1,5", "0x10", "1e", "--1", "+", ".", "1.2.3",
           "9" * 400, "nan(ind)", "\u00e9", "\x00", "\t", "null", "true", "[]", "{}", '"',
           "<", "&amp;", "&bogus;", "\ufeff"]
XML_SPECIAL = ["<", ">", "</x>", "<![CDATA[", "&", "&lt;", "&#0;", "&#xFFFFFF;", "<!--",
               "<?xml version='1.0'?>", "<!DOCTYPE a [<!ENTITY e 'x'>]>", "&e;", "\"", "'",
               "<Model>", "</Model>", "<joint/>", "<body name=\"\">"]


class Hang(Exception):
    """A read exceeded :data:`HANG_SECONDS`."""


def _alarm(signum, frame):
    raise Hang


# ------------------------------------------------------------------------- mutations


def mutate_text(text: str, rng: random.Random, *, xml: bool = False) -> str:
    """One to four random edits of ``text``."""
    for _ in range(rng.randint(1, 4)):
        text = rng.choice(_EDITS)(text, rng, xml)
    return text


def _span(text: str, rng: random.Random) -> tuple[int, int]:
    if not text:
        return 0, 0
    a = rng.randrange(len(text))
    return a, min(len(text), a + rng.choice([1, 2, 5, 20, 200, 2000]))


def _delete(text, rng, xml):
    a, b = _span(text, rng)
    return text[:a] + text[b:]


def _duplicate(text, rng, xml):
    a, b = _span(text, rng)
    return text[:b] + text[a:b] * rng.choice([1, 2, 50]) + text[b:]


def _insert(text, rng, xml):
    a = rng.randrange(len(text) + 1)
    pool = XML_SPECIAL + SPECIAL if xml else SPECIAL
    return text[:a] + rng.choice(pool) + text[a:]


_TOKEN = re.compile(r"(?<![\w.])\d[\w.+-]*")


def _number(text, rng, xml):
    """Replace one number-like token by a special value (one of the first 2,000 tokens
    after a random start, so a long file costs no more than a short one)."""
    start = rng.randrange(len(text) + 1)
    tokens = list(itertools.islice(_TOKEN.finditer(text, start), 2000))
    if not tokens:
        return text
    token = rng.choice(tokens)
    return text[:token.start()] + rng.choice(SPECIAL) + text[token.end():]


def _lines(text, rng, xml):
    lines = text.split("\n")
    i = rng.randrange(len(lines))
    choice = rng.randrange(4)
    if choice == 0:
        del lines[i]
    elif choice == 1:
        lines.insert(i, lines[i])
    elif choice == 2:
        j = rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    else:
        cells = lines[i].split("\t")
        k = rng.randrange(len(cells))
        if rng.random() < 0.5:
            del cells[k]
        else:
            cells.insert(k, rng.choice(SPECIAL))
        lines[i] = "\t".join(cells)
    return "\n".join(lines)


def _truncate(text, rng, xml):
    return text[: rng.randrange(len(text) + 1)]


def _bytes(text, rng, xml):
    a = rng.randrange(len(text) + 1)
    return text[:a] + "".join(chr(rng.randrange(0, 0x3000)) for _ in range(rng.randint(1, 8))) \
        + text[a:]


_EDITS = (_delete, _duplicate, _insert, _number, _number, _lines, _lines, _truncate, _bytes)


def generated_storage(rng: random.Random) -> str:
    """A storage file from scratch: random header keys, labels and cells."""
    header = rng.choice(["", "name\n"])
    for key in rng.sample(["version=1", "nRows=3", "nColumns=2", "inDegrees=yes",
                           "inDegrees=maybe", "DataType=double", "version=x", "=1"],
                          rng.randint(0, 5)):
        header += key + "\n"
    n_cols = rng.randint(0, 6)
    labels = ["time", *rng.choices(["a", "b", "a", "r_knee/value", "", " c", "time"],
                                   k=n_cols)]
    rows = []
    t = 0.0
    for _ in range(rng.randint(0, 8)):
        t += rng.choice([0.01, 0.0, -0.01, 0.01])
        rows.append("\t".join([repr(t), *[rng.choice(SPECIAL + ["1.5", "-2"] * 10)
                                          for _ in range(rng.randint(0, n_cols + 1))]]))
    end = rng.choice(["endheader\n", "endheader\n", "", "endheader\n\n"])
    return header + end + "\t".join(labels) + "\n" + "\n".join(rows) + "\n"


def generated_trc(rng: random.Random) -> str:
    """A TRC file from scratch with random counts that may disagree with the data."""
    m = rng.randint(0, 4)
    frames = rng.randint(0, 5)
    said = [rng.choice(["60", "0", "-1", "x", "nan"]), "60", str(rng.choice([frames, 9])),
            str(rng.choice([m, 2])), rng.choice(["mm", "m", "cm", "furlong"]), "60", "1",
            str(frames)]
    names = "\t".join(f"M{i}\t\t" for i in range(m))
    axes = "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(m))
    rows = []
    for f in range(frames):
        cells = [str(f + 1), repr(f / 60)]
        cells += [rng.choice(SPECIAL + ["1.0"] * 40) for _ in range(3 * m + rng.randint(-1, 1))]
        rows.append("\t".join(cells))
    return ("PathFileType\t4\t(X/Y/Z)\tx.trc\n"
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
            "OrigDataStartFrame\tOrigNumFrames\n" + "\t".join(said) + "\n"
            f"Frame#\tTime\t{names}\n\t\t{axes}\n\n" + "\n".join(rows) + "\n")


# --------------------------------------------------------------------------- readers


class Reader:
    """A reader under test: seeds, a generator, the call and its file suffix."""

    def __init__(self, name: str, seeds: list[Path], call: Callable[[Path], object],
                 suffix: str, *, xml: bool = False,
                 generate: Callable[[random.Random], str] | None = None,
                 cli: Callable[[Path, Path], list[str]] | None = None) -> None:
        self.name, self.call, self.suffix, self.xml = name, call, suffix, xml
        self.seeds = [p.read_text(encoding="utf-8", errors="surrogateescape") for p in seeds]
        self.generate, self.cli = generate, cli

    def sample(self, rng: random.Random) -> str:
        if self.generate is not None and rng.random() < 0.2:
            return self.generate(rng)
        return mutate_text(rng.choice(self.seeds), rng, xml=self.xml)


def _readers(work: Path) -> list[Reader]:
    from tsmc.io.dynamics_setup import read_id_setup
    from tsmc.io.goals import read_goals
    from tsmc.io.loads import read_external_loads
    from tsmc.io.rra_setup import read_rra_setup
    from tsmc.io.scale_setup import read_scale_setup
    from tsmc.io.setups import read_actuator_set, read_cmc_setup, read_cmc_tasks, read_ik_setup
    from tsmc.io.storage import read_storage
    from tsmc.io.trc import read_trc
    from tsmc.osim.convert import convert_osim

    shutil.copy(GAIT / "subject01_walk1_grf.mot", work / "subject01_walk1_grf.mot")
    arm = str(REPO / "models" / "arm26.xml")
    goals = REPO / "examples" / "data" / "arm26_reach_goals.sto"
    setup_readers = {
        "subject01_Setup_IK.xml": read_ik_setup, "subject01_Setup_CMC.xml": read_cmc_setup,
        "gait2354_CMC_Tasks.xml": read_cmc_tasks,
        "gait2354_CMC_Actuators.xml": read_actuator_set,
        "subject01_Setup_RRA.xml": read_rra_setup, "subject01_Setup_Scale.xml": read_scale_setup,
        "subject01_Setup_InverseDynamics.xml": read_id_setup,
    }
    setup_seeds = [GAIT / name for name in setup_readers]

    def read_setup(path: Path) -> object:
        # the seed's reader, chosen by the first bytes the mutation left (tool name)
        text = path.read_text(encoding="utf-8", errors="replace")
        for name, reader in setup_readers.items():
            if _tool_of(name) in text:
                return reader(path)
        return read_ik_setup(path)

    def convert_and_compile(path: Path) -> object:
        from tsmc.model.loading import compile_mjcf_text
        xml, _ = convert_osim(path)
        return compile_mjcf_text(xml, path)

    return [
        Reader("trc", [REPO / "examples" / "data" / "arm26_reach.trc",
                       GAIT / "subject01_walk1.trc"], read_trc, ".trc",
               generate=generated_trc,
               cli=lambda p, out: ["ik", str(p), "--model", arm, "-o", str(out), "--quiet"]),
        Reader("sto/mot", [REPO / "examples" / "data" / "arm26_swing_rk4.mot",
                           GAIT / "reference" / "subject01_walk1_ik.mot",
                           GAIT / "reference" / "ResultsCMC" / "subject01_walk1_pErr.sto"],
               read_storage, ".mot", generate=generated_storage,
               cli=lambda p, out: ["compare", str(p), str(p), "--json", str(out / "c.json")]),
        Reader("goals", [goals], read_goals, ".sto",
               cli=lambda p, out: ["cmc", str(p), "--model", arm, "-o", str(out), "--quiet",
                                   "--t1", "0.1"]),
        Reader("external loads", [GAIT / "subject01_walk1_grf.xml"], read_external_loads,
               ".xml", xml=True,
               cli=lambda p, out: ["cmc", str(goals), "--model", arm, "--external-loads",
                                   str(p), "-o", str(out), "--quiet", "--t1", "0.1"]),
        Reader("setups", setup_seeds, read_setup, ".xml", xml=True),
        Reader("osim", [DATA / "constrained" / "closed_kinematic_chain.osim",
                        DATA / "constrained" / "absolute_coordinates.osim"],
               convert_and_compile, ".osim", xml=True,
               cli=lambda p, out: ["convert", str(p), "-o", str(out / "m.xml")]),
    ]


def _tool_of(seed_name: str) -> str:
    return {"subject01_Setup_IK.xml": "<InverseKinematicsTool",
            "subject01_Setup_CMC.xml": "<CMCTool",
            "gait2354_CMC_Tasks.xml": "<CMC_TaskSet",
            "gait2354_CMC_Actuators.xml": "<ForceSet",
            "subject01_Setup_RRA.xml": "<RRATool",
            "subject01_Setup_Scale.xml": "<ScaleTool",
            "subject01_Setup_InverseDynamics.xml": "<InverseDynamicsTool"}[seed_name]


# ---------------------------------------------------------------------------- running


def fuzz_reader(reader: Reader, count: int, rng: random.Random, work: Path
                ) -> tuple[Counter[str], list[str], float]:
    """``(outcomes, findings, seconds)`` of ``count`` inputs through ``reader.call``."""
    from tsmc.errors import TsmcError

    outcomes: Counter[str] = Counter()
    findings: list[str] = []
    path = work / f"input{reader.suffix}"
    start = time.perf_counter()
    for i in range(count):
        text = reader.sample(rng)
        path.write_text(text, encoding="utf-8", errors="surrogateescape")
        signal.setitimer(signal.ITIMER_REAL, HANG_SECONDS)
        try:
            with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(
                    io.StringIO()):
                reader.call(path)
            outcomes["accepted"] += 1
        except Hang:
            findings.append(_saved(work, reader, i, text, "hang over 5 s"))
        except TsmcError as exc:
            message = str(exc)
            if "\n" in message or not message.strip():
                findings.append(_saved(work, reader, i, text,
                                       f"{type(exc).__name__} not one line: {message!r}"))
            outcomes[type(exc).__name__] += 1
        except Exception as exc:  # noqa: BLE001 - every other exception is a finding
            where = traceback.extract_tb(exc.__traceback__)[-1]
            findings.append(_saved(work, reader, i, text, f"{type(exc).__name__}: {exc} "
                                   f"({Path(where.filename).name}:{where.lineno})"))
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
    return outcomes, findings, time.perf_counter() - start


def _saved(work: Path, reader: Reader, i: int, text: str, what: str) -> str:
    keep = work.parent / "findings"
    keep.mkdir(exist_ok=True)
    name = f"{reader.name.replace('/', '_').replace(' ', '_')}_{i}{reader.suffix}"
    (keep / name).write_text(text, encoding="utf-8", errors="surrogateescape")
    return f"{reader.name} #{i}: {what} [{keep / name}]"


def fuzz_cli(reader: Reader, count: int, rng: random.Random, work: Path
             ) -> tuple[int, int, list[str]]:
    """``(failed, succeeded, findings)`` of ``count`` inputs through the command line: a
    failing command leaves no output and no temporary file."""
    from tsmc.cli.main import main

    failed = succeeded = 0
    findings = []
    for i in range(count):
        case = work / f"cli{i}"
        case.mkdir()
        path = case / f"input{reader.suffix}"
        if reader.name == "external loads":
            shutil.copy(work / "subject01_walk1_grf.mot", case)
        path.write_text(reader.sample(rng), encoding="utf-8", errors="surrogateescape")
        out = case / "out"
        argv = reader.cli(path, out)
        if argv[0] in ("compare", "convert"):
            out.mkdir()
        before = set(case.rglob("*"))
        with contextlib.redirect_stderr(io.StringIO()) as err, contextlib.redirect_stdout(
                io.StringIO()):
            code = main(argv)
        left = sorted(str(p.relative_to(case)) for p in set(case.rglob("*")) - before)
        if code == 0:
            succeeded += 1
        else:
            failed += 1
            if left:
                findings.append(f"{reader.name} cli #{i}: exit {code} left {left}")
            if code == 1 or err.getvalue().count("\n") != 1:
                findings.append(f"{reader.name} cli #{i}: exit {code}: {err.getvalue()!r}")
        shutil.rmtree(case)
    return failed, succeeded, findings


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=10_000, help="inputs per reader")
    parser.add_argument("--cli", type=int, default=20, help="inputs per reader via the CLI")
    parser.add_argument("--seed", type=int, default=12)
    parser.add_argument("--only", default=None, help="one reader (trc, sto/mot, goals, ...)")
    args = parser.parse_args(argv)
    if not GAIT.is_dir():
        print(f"reference data not found at {DATA} (set TSMC_SHARED_DATA)", file=sys.stderr)
        return 2
    os.environ.setdefault("MUJOCO_GL", "disable")
    signal.signal(signal.SIGALRM, _alarm)
    import mujoco
    import numpy as np
    from threadpoolctl import threadpool_limits

    mujoco.set_mju_user_warning(lambda text: None)  # a mutated model may warn
    np.seterr(all="ignore")
    rng = random.Random(args.seed)
    started = time.perf_counter()
    all_findings: list[str] = []
    with tempfile.TemporaryDirectory(prefix="tsmc-fuzz-") as tmp, threadpool_limits(1):
        work = Path(tmp) / "work"
        work.mkdir()
        os.environ.setdefault("TSMC_CACHE_DIR", str(Path(tmp) / "cache"))
        for reader in _readers(work):
            if args.only not in (None, reader.name):
                continue
            outcomes, findings, seconds = fuzz_reader(reader, args.count, rng, work)
            line = ", ".join(f"{k} {v}" for k, v in outcomes.most_common())
            print(f"{reader.name}: {args.count} inputs in {seconds:.1f} s, "
                  f"{len(findings)} findings; {line}", flush=True)
            if reader.cli is not None and args.cli:
                failed, ok, cli_findings = fuzz_cli(reader, args.cli, rng, work)
                print(f"  cli: {args.cli} inputs, {failed} failed, {ok} succeeded, "
                      f"{len(cli_findings)} findings", flush=True)
                findings += cli_findings
            for finding in findings[:20]:
                print(f"  FINDING {finding}")
            all_findings += findings
        if all_findings:
            saved = Path(tempfile.gettempdir()) / "tsmc-fuzz-findings"
            shutil.rmtree(saved, ignore_errors=True)
            if (Path(tmp) / "findings").is_dir():
                shutil.copytree(Path(tmp) / "findings", saved)
                print(f"inputs of the findings: {saved}")
    print(f"total: {len(all_findings)} findings in {time.perf_counter() - started:.0f} s")
    return 1 if all_findings else 0


if __name__ == "__main__":
    sys.exit(main())
