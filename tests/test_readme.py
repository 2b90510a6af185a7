"""The README's main job runs as written (from the repository root, outputs in a temp dir)."""

from __future__ import annotations

import importlib
import importlib.util
import re
import shlex
from pathlib import Path

from tsmc.cli.main import main

REPO_ROOT = Path(__file__).resolve().parents[1]


def _main_job() -> list[list[str]]:
    """The Main job's commands (continued lines joined) on the files shipped with tsmc;
    those on the reference data run in test_documented_commands."""
    text = (REPO_ROOT / "README.md").read_text()
    section = text.split("## Main job", 1)[1].split("\n## ", 1)[0]
    lines = [line for line in section.replace("\\\n", " ").splitlines()
             if line.startswith("    tsmc ")]
    return [shlex.split(line) for line in lines if "../shared/" not in line]


def test_readme_main_job_runs(tmp_path, monkeypatch, capsys):
    commands = _main_job()
    assert [c[1] for c in commands] == ["ik", "cmc", "cmc", "compare"]
    monkeypatch.chdir(REPO_ROOT)
    for command in commands:
        argv = [str(tmp_path / a) if a == "out" or a.startswith("out/") else a
                for a in command[1:]]
        assert main(argv) == 0, command
    assert "summary: 8 matched" in capsys.readouterr().out



def _library_example() -> str:
    """The first code block of the Library section (indented lines and the blank lines
    between them), dedented."""
    text = (REPO_ROOT / "README.md").read_text()
    lines = text.split("## Library", 1)[1].split("\n## ", 1)[0].splitlines()
    first = next(k for k, line in enumerate(lines) if line.startswith("    "))
    block = []
    for line in lines[first:]:
        if line and not line.startswith("    "):
            break
        block.append(line[4:])
    return "\n".join(block).strip() + "\n"


def test_readme_library_example_runs(tmp_path, monkeypatch, capsys):
    code = _library_example()
    assert "tsmc.write_ik(" in code and "tsmc.write_cmc(" in code
    monkeypatch.chdir(REPO_ROOT)
    exec(compile(code.replace('"out/', f'"{tmp_path}/'), "README.md", "exec"), {})
    printed = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in printed] == ["r_shoulder_elev", "r_elbow_flex"]
    assert (tmp_path / "cmc" / "arm26_reach_states.sto").is_file()


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # a parent is a module, not a package
        return False


def test_readme_architecture_names_modules_that_exist():
    """Every module the Architecture section names (``tsmc/x/y.py``, ``pipelines/cmc/z.py``
    or a dotted ``tsmc.x.y``) is in the tree."""
    text = (REPO_ROOT / "README.md").read_text()
    section = text.split("## Architecture", 1)[1].split("\n## ", 1)[0]
    paths = set(re.findall(r"`((?:tsmc/|pipelines/|cli/)[\w/]+\.py)`", section))
    dotted = set(re.findall(r"`(tsmc(?:\.\w+)+)`", section))
    assert len(paths) > 10 and len(dotted) > 15
    for path in paths:
        where = REPO_ROOT / (f"tsmc/{path}" if path.startswith("pipelines/") else path)
        assert where.is_file(), path
    for name in dotted:
        module = name
        while module and not _is_module(module):
            module = module.rpartition(".")[0]  # a function or class of a module
        assert module, name
        if module != name:
            attribute = name[len(module) + 1:]
            assert hasattr(importlib.import_module(module), attribute.split(".")[0]), name
