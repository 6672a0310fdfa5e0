"""``workcell urdf check`` passes on the committed description (check_urdf included)."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest


@pytest.mark.skipif(shutil.which("check_urdf") is None, reason="liburdfdom-tools not installed")
def test_urdf_check_passes():
    proc = subprocess.run([sys.executable, "-m", "workcell.cli", "urdf", "check"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "FAIL" not in proc.stderr
    assert "PASS    check_urdf" in proc.stderr
