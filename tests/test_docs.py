"""Documentation is part of the interface: the public API is documented, the README's output
contract names the columns and keys the code writes, and its test command is the CI's."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import quadctl
from quadctl.analysis.metrics import METRIC_KEYS, SMC_METRIC_KEYS

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_public_api_has_docstrings():
    missing = []
    for name in quadctl.__all__:
        obj = getattr(quadctl, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            if not (obj.__doc__ or "").strip():
                missing.append(name)
            for meth_name, meth in inspect.getmembers(obj, inspect.isfunction):
                if not meth_name.startswith("_") and meth.__module__.startswith("quadctl"):
                    if not (meth.__doc__ or "").strip():
                        missing.append(f"{name}.{meth_name}")
    assert not missing, f"undocumented public API: {missing}"


def test_readme_documents_every_timeseries_column_and_metric():
    for base in ("paper-fl", "paper-asmc"):
        result = quadctl.simulate(quadctl.load_scenario(base, {"sim.duration": 0.05}))
        for column in result.columns():
            assert re.search(rf"`[^`]*\b{re.escape(column)}\b[^`]*`", README), column
    for key in METRIC_KEYS + SMC_METRIC_KEYS:
        assert key in README, key


def test_readme_starts_with_the_two_commands_and_ci_runs_the_test_command():
    blocks = re.findall(r"^    (\S.*)$", README, flags=re.M)
    install_run, install_test = blocks[0], blocks[1]
    assert install_run.startswith("pip install .") and "quadctl reproduce" in install_run
    assert "[test]" in install_test and "pytest" in install_test
    ci = (ROOT / ".ci" / "run").read_text()
    assert install_test in ci.splitlines()
