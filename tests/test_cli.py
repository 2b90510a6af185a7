"""CLI conventions shared by every subcommand: help with examples, exit codes, one-line errors."""

from __future__ import annotations

import pytest
from tsmc.cli import main as cli_main

from tsmc.errors import NumericalError, SolverError, TsmcError
from tsmc.solvers.redundancy import RedundancyError


def _subcommands() -> list[str]:
    parser = cli_main.build_parser()
    action = next(a for a in parser._actions if a.dest == "command")  # noqa: SLF001
    return sorted(action.choices)


@pytest.mark.parametrize("command", _subcommands())
def test_every_subcommand_help_shows_an_example(command, capsys):
    assert cli_main.main([command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "example:" in out
    block = out.split("example:\n", 1)[1].split("\n\n")[0].splitlines()
    for previous, line in zip(["", *block], block, strict=False):  # a command, or continued
        assert line.startswith("  tsmc ") or (previous.endswith(" \\")
                                               and line.startswith("      ")), line
    example_lines = [line for line in block if line.startswith("  tsmc ")]
    assert any(f"tsmc {command}" in line for line in example_lines)


def test_usage_errors_exit_2_with_one_line(capsys):
    assert cli_main.main(["no-such-command"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tsmc: error:") and err.count("\n") == 1


@pytest.mark.parametrize("argv", [[], ["--debug"]])
def test_no_command_prints_usage_and_hint_exit_2(argv, capsys):
    assert cli_main.main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    usage, hint = captured.err.splitlines()
    assert usage.startswith("usage: tsmc ") and "COMMAND" in usage
    assert hint == "tsmc: error: no command given; run 'tsmc --help'"


def test_help_lists_the_exit_codes(capsys):
    assert cli_main.main(["--help"]) == 0
    epilog = capsys.readouterr().out.split("exit codes:", 1)[1]
    codes = [int(line.split()[0]) for line in epilog.strip().splitlines()]
    assert codes == [code for code, _ in cli_main.EXIT_CODES] == [0, 1, 2, 3, 130, 141, 143]


def test_user_error_is_one_line_exit_2(tmp_path, capsys):
    missing = tmp_path / "missing.sto"
    assert cli_main.main(["compare", str(missing), str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tsmc: error:") and str(missing) in err and err.count("\n") == 1


def _every_command_raises(monkeypatch, error: BaseException) -> None:
    """Make every subcommand's ``run`` raise ``error``."""

    def broken(args):
        raise error

    parser = cli_main.build_parser()

    def build_parser():
        parser.set_defaults(run=broken)
        for action in parser._actions:  # noqa: SLF001
            if action.dest == "command":
                for sub in action.choices.values():
                    sub.set_defaults(run=broken)
        return parser

    monkeypatch.setattr(cli_main, "build_parser", build_parser)


def test_numerical_errors_are_tsmc_errors_but_not_input_errors():
    assert issubclass(SolverError, NumericalError) and issubclass(RedundancyError, SolverError)
    assert issubclass(NumericalError, TsmcError)


@pytest.mark.parametrize(
    "error", [SolverError("projection stalled"), RedundancyError("primal_infeasible", 0.1, 2)]
)
def test_numerical_failure_exits_3_with_one_line(monkeypatch, capsys, error):
    _every_command_raises(monkeypatch, error)
    assert cli_main.main(["inspect"]) == 3
    err = capsys.readouterr().err
    assert err == f"tsmc: numerical failure: {error}\n"
    assert cli_main.main(["--debug", "inspect"]) == 3
    assert "Traceback" in capsys.readouterr().err


def test_interrupt_exits_130(monkeypatch, capsys):
    _every_command_raises(monkeypatch, KeyboardInterrupt())
    assert cli_main.main(["inspect"]) == 130
    assert capsys.readouterr().err == "tsmc: interrupted\n"


def test_internal_failure_exits_1_and_debug_shows_traceback(monkeypatch, capsys):
    _every_command_raises(monkeypatch, RuntimeError("boom"))
    assert cli_main.main(["inspect"]) == 1
    err = capsys.readouterr().err
    assert "internal error: RuntimeError: boom" in err and "Traceback" not in err
    assert cli_main.main(["--debug", "inspect"]) == 1
    assert "Traceback" in capsys.readouterr().err


_THREADS_PROBE = """
import json, os, sys
for variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.pop(variable, None)
import tsmc.cli.inspect as inspect_command
from tsmc.cli.main import main
original = inspect_command.run
def probe(args):
    import numpy, scipy.linalg
    from threadpoolctl import threadpool_info
    print(json.dumps([i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]))
    return original(args)
inspect_command.run = probe
sys.exit(main(["inspect"]))
"""


def test_commands_run_on_one_blas_thread():
    """Every BLAS library numpy and scipy load runs one thread while a command runs, though
    the subcommands import them only then (the limit must reach libraries loaded late)."""
    import json
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-c", _THREADS_PROBE], capture_output=True,
                            text=True, check=True)
    threads = json.loads(result.stdout.splitlines()[0])
    assert threads and all(n == 1 for n in threads), threads
