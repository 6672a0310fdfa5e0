"""Shared fixtures: an explicit pybullet client per test, and the CLI runner (:mod:`tests.helpers.cli`).

``tests`` is a package (``tests/__init__.py``), so pytest puts the repository root on ``sys.path`` and
the helpers are imported as ``tests.helpers.*`` from any working directory.
"""

from __future__ import annotations

import pytest

from tests.helpers.cli import run_cli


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


@pytest.fixture
def cli():
    return run_cli
