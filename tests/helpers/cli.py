"""Run the ``workcell`` command line as a user would: a subprocess from the repository root."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``workcell ARGS`` as a user would, in a subprocess; returns the completed process."""
    env = dict(os.environ, CI="1")
    return subprocess.run(
        [sys.executable, "-m", "workcell.cli", *args],
        capture_output=True, text=True, cwd=cwd or REPO, env=env, timeout=timeout, check=False,
    )
