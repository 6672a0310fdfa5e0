"""Shared fixtures: an explicit pybullet client per test, and a helper to run the CLI in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def client():
    """A fresh headless pybullet client, disconnected after the test."""
    import pybullet as p

    cid = p.connect(p.DIRECT)
    try:
        yield cid
    finally:
        if p.isConnected(physicsClientId=cid):
            p.disconnect(physicsClientId=cid)


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``workcell ARGS`` as a user would, in a subprocess; returns the completed process."""
    env = dict(os.environ, CI="1")
    return subprocess.run(
        [sys.executable, "-m", "workcell.cli", *args],
        capture_output=True, text=True, cwd=cwd or REPO, env=env, timeout=timeout, check=False,
    )


@pytest.fixture
def cli():
    return run_cli
