"""The public API of ``tsmc``: every exported name resolves, and importing the package or the
command line loads no numerical library."""

from __future__ import annotations

import json
import pkgutil
import subprocess
import sys

import pytest

import tsmc

HEAVY = ("cvxpy", "scipy", "mujoco", "pandas", "numpy", "clarabel", "threadpoolctl")
"""Top-level packages that only running a command (or using a pipeline) may import."""


@pytest.mark.parametrize("name", tsmc.__all__)
def test_every_public_name_resolves(name):
    value = getattr(tsmc, name)
    assert value is not None
    if name != "__version__":
        assert getattr(value, "__name__", None) is not None


def test_public_names_are_listed_and_do_not_shadow_submodules():
    assert len(set(tsmc.__all__)) == len(tsmc.__all__)
    assert set(tsmc.__all__) <= set(dir(tsmc))
    submodules = {info.name for info in pkgutil.iter_modules(tsmc.__path__)}
    assert not set(tsmc.__all__) & submodules


def test_unknown_attribute_raises_attribute_error():
    with pytest.raises(AttributeError, match="no_such_name"):
        tsmc.no_such_name  # noqa: B018


def test_verbs_are_the_functions_of_the_subcommands():
    from tsmc.model.loading import load_model_any
    from tsmc.pipelines.ik import run_ik
    from tsmc.pipelines.ik_outputs import write_ik
    from tsmc.reports.compare import run_compare, write_compare

    assert tsmc.ik is run_ik and tsmc.write_ik is write_ik
    assert tsmc.compare is run_compare and tsmc.write_compare is write_compare
    assert tsmc.load_model is load_model_any


@pytest.mark.parametrize("verb", ["ik", "cmc", "analyze", "compare", "convert"])
def test_every_verb_has_a_writer(verb):
    assert verb in tsmc.__all__ and f"write_{verb}" in tsmc.__all__


@pytest.mark.parametrize("statement", ["import tsmc", "import tsmc.cli.main"])
def test_import_loads_no_numerical_library(statement):
    code = (
        f"import json, sys; {statement}; "
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    loaded = set(json.loads(result.stdout))
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def test_help_loads_no_numerical_library():
    code = (
        "import json, sys\n"
        "from tsmc.cli.main import main\n"
        "for command in ([], ['analyze'], ['batch'], ['cmc'], ['compare'], ['convert'], "
        "['ik'], ['inspect']):\n"
        "    assert main([*command, '--help']) == 0\n"
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    loaded = set(json.loads(result.stdout.splitlines()[-1]))
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))
