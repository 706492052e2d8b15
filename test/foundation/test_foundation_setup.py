"""The workspace set-up is idempotent: a second run with nothing changed does nothing."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.setup_noop
def test_second_setup_run_is_a_no_op():
    # `make test` has just run the set-up; running it again must find everything up to date.
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "setup_workspace.py")], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    lines = result.stdout.splitlines()
    for step in ("venv", "packages", "patch", "build"):
        assert f"[setup] {step}: up to date" in lines, f"step {step} did work:\n{result.stdout}"
    assert "nothing to do" in lines[-1]
