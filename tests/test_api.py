"""The public Python API (``import ucat_twin``): imported lazily (no MuJoCo, no numba until a name
is used), every name documented with an example that runs here (doctest), the deprecation shim,
and the docs page's code blocks executed."""

from __future__ import annotations

import doctest
import inspect
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import ucat_twin

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = [n for n in ucat_twin.__all__ if n != "__version__"]
CONSTANTS = ("FIN_NAMES", "FAULT_KINDS")


def test_importing_the_package_imports_neither_mujoco_nor_numba():
    code = ("import sys, ucat_twin; print(sorted(m for m in ('mujoco', 'numba', 'numpy', 'scipy') "
            "if m in sys.modules)); ucat_twin.FaultSpec; print('mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]"
    assert out[1] == "False"  # a light name stays light


def test_every_public_name_resolves_and_is_listed_by_dir():
    for name in PUBLIC:
        assert getattr(ucat_twin, name) is not None
    assert set(PUBLIC) <= set(dir(ucat_twin))
    assert ucat_twin.FIN_NAMES == ("FR", "RR", "RL", "FL")
    assert set(ucat_twin.FAULT_KINDS) == {"dead", "stuck", "partial"}
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        ucat_twin.nonexistent  # noqa: B018


@pytest.mark.parametrize("name", [n for n in PUBLIC if n not in CONSTANTS])
def test_every_public_name_has_a_docstring_with_an_example(name):
    obj = getattr(ucat_twin, name)
    doc = inspect.getdoc(obj) or ""
    assert "Example" in doc and (">>>" in doc or "::" in doc), f"{name}: no example"
    if inspect.isfunction(obj) and inspect.signature(obj).parameters:
        assert "Args:" in doc and "Returns:" in doc, f"{name}: no Args/Returns"


def _examples():
    finder = doctest.DocTestFinder(recurse=False)
    seen = set()
    for name in ["ucat_twin", *PUBLIC]:
        obj = ucat_twin if name == "ucat_twin" else getattr(ucat_twin, name)
        if name in CONSTANTS or id(obj) in seen:
            continue
        seen.add(id(obj))
        for test in finder.find(obj, name, globs={}):
            if test.examples:
                yield pytest.param(test, id=name)


@pytest.mark.parametrize("test", list(_examples()))
def test_the_docstring_example_runs(test):
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    try:
        runner.run(test, out=lambda text: pytest.fail(text, pytrace=False))
    finally:
        from ucat_twin.control.laws import REGISTRY
        from ucat_twin.control.laws.user import BUILT_IN

        for n in [n for n in REGISTRY if n.startswith("doc_") and n not in BUILT_IN]:
            del REGISTRY[n]  # an example that failed half-way leaves no law behind
    assert runner.failures == 0


def test_every_function_example_that_is_not_a_doctest_is_a_stated_exception():
    """run_campaign's example starts worker processes; it is the only one not run here."""
    plain = [n for n in PUBLIC if n not in CONSTANTS and ">>>" not in (inspect.getdoc(getattr(ucat_twin, n)) or "")]
    assert plain == ["run_campaign"]


def test_a_moved_name_warns_and_returns_the_new_object():
    with pytest.warns(DeprecationWarning, match=r"ucat_twin\.run_scenario is deprecated since 0\.1\.0; use ucat_twin\.run"):
        old = ucat_twin.run_scenario
    assert old is ucat_twin.run
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ucat_twin.run  # noqa: B018  (the new name does not warn)


def test_load_scenario_by_name_and_its_errors():
    s = ucat_twin.load_scenario("fr_smc", seed=3)
    assert s.name == "fr_smc" and s.seed == 3
    with pytest.raises(ucat_twin.ConfigError, match=r"scenario 'fr_smcc': no such file or scenario name; did you mean 'fr_smc'\?"):
        ucat_twin.load_scenario("fr_smcc")
    with pytest.raises(ucat_twin.ConfigError, match=r"scenario = 3 is invalid"):
        ucat_twin.load_scenario(3)
    with pytest.raises(ucat_twin.ConfigError, match=r"data = list is invalid"):
        ucat_twin.scenario_from_dict([])
    with pytest.raises(ucat_twin.ConfigError, match=r"result = str is invalid; allowed: a RunResult"):
        ucat_twin.write_run("x", "y")


def _doc_blocks(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)


def test_the_python_api_page_runs(tmp_path, monkeypatch):
    """Every Python block of docs/python-api.md, in order, in one namespace (in a scratch folder)."""
    from ucat_twin.control.laws import REGISTRY
    from ucat_twin.control.laws.user import BUILT_IN

    blocks = _doc_blocks(ROOT / "docs" / "python-api.md")
    assert blocks, "no python blocks"
    monkeypatch.chdir(tmp_path)
    before = set(REGISTRY)
    ns: dict = {}
    try:
        for code in blocks:
            exec(compile(code, "docs/python-api.md", "exec"), ns)  # noqa: S102
    finally:
        for n in set(REGISTRY) - before - set(BUILT_IN):
            del REGISTRY[n]
    assert (tmp_path / "runs" / "my_pd" / "metrics.json").is_file()
