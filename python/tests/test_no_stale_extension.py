"""No compiled extension is tracked (issue 31, item 4): a committed `_core.abi3.so` under
python/python/consistency_il/ once shadowed the built one with `PYTHONPATH=python/python` and
lacked `exempt_dims` and the `noise_*` settings. .ci/run refuses a tracked one before building;
this checks the same from the tests, and that the imported extension has the current settings."""

import shutil
import subprocess

import pytest

import consistency_il as cil
from conftest import REPO


def test_the_imported_extension_has_the_current_settings():
    rule = cil.ConsensusRule(exempt_dims=[0], noise_gate=100.0, noise_demo_var=0.05)
    assert rule.config["exempt_dims"] == [0] and rule.config["noise_gate"] == 100.0


def test_no_compiled_file_is_tracked():
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    listed = subprocess.run(
        ["git", "ls-files", "--", "*.so", "*.so.*", "*.pyd", "*.dylib", "*.whl"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    if listed.returncode != 0:
        pytest.skip(f"not a git checkout: {listed.stderr.strip()}")
    assert listed.stdout == "", f"compiled files are tracked by git:\n{listed.stdout}"
