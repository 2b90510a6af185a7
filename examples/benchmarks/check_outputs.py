"""Check that two versions of tsmc write the same outputs: run a fixed job list, then diff.

``run DIR`` runs, with the tsmc importable by this interpreter, the README's main job on the
bundled arm26 files and the gait2354 jobs of the README and the benchmarks (TSDIK and
optimisation IK of walk1 0.4-1.6 s, TSCMC on the IK goals, joint-space CMC on OpenSim's RRA
kinematics with muscles and with torques, analyze, compare, and the conversion of gait2354
and MoBL), each into its own folder of ``DIR``, with a fresh model cache inside ``DIR``.

``diff A B`` compares every file of A with the same file of B:

* storage and marker tables (``.sto``, ``.mot``, ``.trc``, ``.csv``): the same labels, and
  every number within ``--tol`` (default 1e-10) in ``|a - b| <= tol * max(1, |a|)``;
* JSON: the same keys, numbers as above, except keys that hold wall times or memory
  (``*seconds*``, ``*time_s*``, ``*timings*``, ``*_ms``, ``*rss*``, ``*wall*``);
* MJCF and other text: line by line, numbers as above; report lines that give wall times
  (``... s``/``ms`` after a number on a line about time) are skipped;

and each run folder's own path, where outputs name it, reads the same on both sides.

It prints one line per differing file and ends with ``N files, M differ``; exit code 1 when
any differs or a file is missing on one side.

Run: ``python examples/benchmarks/check_outputs.py run /tmp/before`` on the old tree,
the same with ``/tmp/after`` on the new one, then ``... diff /tmp/before /tmp/after``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?|nan|inf", re.IGNORECASE)
TIMING_KEY = re.compile(r"seconds|time_s|timings|_ms$|rss|wall|elapsed|duration",
                        re.IGNORECASE)
TIMING_LINE = re.compile(r"\d\s*(?:s|ms)\b.*|wall|took|elapsed|per frame|real time",
                         re.IGNORECASE)


def _jobs(data: Path) -> list[tuple[str, list[str]]]:
    """(folder, tsmc arguments) of every job; ``{out}`` is the job's folder."""
    gait = data / "gait2354"
    arm = ["--model", str(ROOT / "models" / "arm26.xml")]
    examples = ROOT / "examples" / "data"
    jobs = [
        ("arm_ik", ["ik", str(examples / "arm26_reach.trc"), *arm, "-o", "{out}"]),
        ("arm_task", ["cmc", str(examples / "arm26_reach_goals.sto"), *arm, "-o", "{out}"]),
        ("arm_joint", ["cmc", "{root}/arm_task/arm26_reach_states.sto", *arm, "-o", "{out}"]),
        ("arm_compare", ["compare", "{root}/arm_task/arm26_reach_controls.sto",
                         "{root}/arm_joint/arm26_reach_states_controls.sto",
                         "--json", "{out}/compare.json"]),
    ]
    if not gait.is_dir():
        return jobs
    model = str(gait / "subject01_simbody.osim")
    adjusted = str(gait / "subject01_simbody_adjusted.osim")
    trc = str(gait / "subject01_walk1.trc")
    setup = str(gait / "subject01_Setup_IK.xml")
    cmc_files = ["--external-loads", str(gait / "subject01_walk1_grf.xml"),
                 "--actuators", str(gait / "gait2354_CMC_Actuators.xml")]
    rra = str(gait / "reference" / "ResultsRRA" / "subject01_walk1_RRA_Kinematics_q.sto")
    window = ["--t0", "0.83", "--t1", "1.19"]
    jobs += [
        ("gait_ik_tsdik", ["ik", trc, "--model", model, "--setup", setup, "--method", "tsdik",
                           "-o", "{out}"]),
        ("gait_ik_opt", ["ik", trc, "--model", model, "--setup", setup, "--method", "opt",
                         "--filter", "6", "-o", "{out}"]),
        ("gait_tscmc", ["cmc", "{root}/gait_ik_opt/subject01_walk1_goals.sto", "--model",
                        adjusted, *cmc_files, "--kp", "900", "--kd", "60", "-o", "{out}"]),
        ("gait_joint_muscles", ["cmc", rra, "--model", adjusted, *cmc_files, "--tasks",
                                str(gait / "gait2354_CMC_Tasks.xml"), *window, "-o", "{out}"]),
        ("gait_joint_torque", ["cmc", rra, "--model", adjusted, *cmc_files, "--tasks",
                               str(gait / "gait2354_CMC_Tasks.xml"), "--actuation", "torque",
                               *window, "-o", "{out}"]),
        ("gait_analyze", ["analyze", model, "--coordinates",
                          "{root}/gait_ik_opt/subject01_walk1_ik.mot", "-o", "{out}"]),
        ("gait_compare", ["compare", str(gait / "reference" / "subject01_walk1_ik.mot"),
                          "{root}/gait_ik_opt/subject01_walk1_ik.mot",
                          "--json", "{out}/compare.json"]),
        ("gait_convert", ["convert", model, "-o", "{out}/gait2354.xml", "--report"]),
    ]
    mobl = data / "upper_limb" / "MoBL_ARMS_module3_samemuscles.osim"
    if mobl.is_file():
        jobs.append(("mobl_convert", ["convert", str(mobl), "-o", "{out}/mobl.xml",
                                      "--report"]))
    return jobs


def run(root: Path, data: Path) -> int:
    root.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, TSMC_CACHE_DIR=str(root / ".cache"))
    failed = 0
    for name, arguments in _jobs(data):
        out = root / name
        out.mkdir(exist_ok=True)
        argv = [a.format(out=out, root=root) for a in arguments]
        code = "import sys; from tsmc.cli.main import main; sys.exit(main(sys.argv[1:]))"
        result = subprocess.run([sys.executable, "-c", code, *argv], env=env,
                                capture_output=True, text=True, check=False)
        (out / "stdout.txt").write_text(result.stdout)
        print(f"{name}: exit {result.returncode}")
        if result.returncode != 0:
            print(result.stderr.strip(), file=sys.stderr)
            failed += 1
    return 1 if failed else 0


def _close(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= tol * max(1.0, abs(a))


def _text_difference(a: str, b: str, tol: float, skip_timing: bool) -> str | None:
    lines_a, lines_b = a.splitlines(), b.splitlines()
    if len(lines_a) != len(lines_b):
        return f"{len(lines_a)} lines against {len(lines_b)}"
    for number, (x, y) in enumerate(zip(lines_a, lines_b, strict=True), start=1):
        if skip_timing and TIMING_LINE.search(x):
            continue
        if NUMBER.sub("#", x) != NUMBER.sub("#", y):
            return f"line {number}: {x[:80]!r} against {y[:80]!r}"
        for u, v in zip(NUMBER.findall(x), NUMBER.findall(y), strict=True):
            if not _close(float(u), float(v), tol):
                return f"line {number}: {u} against {v}"
    return None


def _json_difference(a, b, tol: float, where: str = "") -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return f"{where}: keys {sorted(set(a) ^ set(b))} on one side only"
        for key in a:
            if TIMING_KEY.search(key):
                continue
            found = _json_difference(a[key], b[key], tol, f"{where}.{key}")
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{where}: {len(a)} items against {len(b)}"
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            found = _json_difference(x, y, tol, f"{where}[{k}]")
            if found:
                return found
        return None
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool):
        return None if _close(float(a), float(b), tol) else f"{where}: {a} against {b}"
    if isinstance(a, str) and isinstance(b, str):
        return _text_difference(a, b, tol, skip_timing=True) and f"{where}: {a!r} against {b!r}"
    return None if a == b else f"{where}: {a!r} against {b!r}"


def difference(a: Path, b: Path, tol: float, roots: tuple[Path, Path]) -> str | None:
    """Why the files differ, or ``None``; each run folder's own path reads ``<root>``."""
    text_a = a.read_text().replace(str(roots[0]), "<root>")
    text_b = b.read_text().replace(str(roots[1]), "<root>")
    if a.suffix == ".json":
        return _json_difference(json.loads(text_a), json.loads(text_b), tol)
    return _text_difference(text_a, text_b, tol, skip_timing=a.suffix in (".md", ".txt"))


def diff(a_root: Path, b_root: Path, tol: float) -> int:
    def files(root: Path) -> set[Path]:
        return {p.relative_to(root) for p in root.rglob("*")
                if p.is_file() and ".cache" not in p.parts}

    a_files, b_files = files(a_root), files(b_root)
    differing = 0
    for missing in sorted(a_files ^ b_files):
        print(f"{missing}: only in {a_root if missing in a_files else b_root}")
        differing += 1
    for name in sorted(a_files & b_files):
        found = difference(a_root / name, b_root / name, tol, (a_root, b_root))
        if found:
            print(f"{name}: {found}")
            differing += 1
    print(f"{len(a_files | b_files)} files, {differing} differ (tolerance {tol:g})")
    return 1 if differing else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run_parser = sub.add_parser("run", help="run the jobs into DIR")
    run_parser.add_argument("dir", type=Path)
    run_parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    diff_parser = sub.add_parser("diff", help="compare two run folders")
    diff_parser.add_argument("a", type=Path)
    diff_parser.add_argument("b", type=Path)
    diff_parser.add_argument("--tol", type=float, default=1e-10)
    args = parser.parse_args()
    if args.command == "run":
        return run(args.dir, args.data)
    return diff(args.a, args.b, args.tol)


if __name__ == "__main__":
    sys.exit(main())
