"""Keeping native libraries' output off the command's streams: the one place file descriptors are redirected.

Native code (pybullet's build-time banner on stderr, the EGL plugin's GL strings and the fixed-link merge
report on the C-level stdout) writes to file descriptors 1 and 2 directly, past Python's ``sys.stdout``
and ``sys.stderr``. The command-line contract gives standard output to the ``--json -`` document and
standard error to one-line messages, so these context managers point the descriptors elsewhere while
native code runs. Each says where the output goes in its name.

``planning/pybullet_checker.py`` keeps one small helper of its own for the merge report
(``planning`` may not import ``workcell``); everything in ``workcell`` uses this module.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator

STDOUT_FD = 1
STDERR_FD = 2


def flush_c_stdio() -> None:
    """Flush C's stdio buffers (``fflush(NULL)``), so text native code has printed but not yet written
    goes where its descriptor points now."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


@contextlib.contextmanager
def _descriptor_discarded(fd: int) -> Iterator[int]:
    """Point descriptor ``fd`` at /dev/null for the block, then back; the block gets a descriptor of where
    ``fd`` pointed before (closed afterwards). C's stdio is flushed before ``fd`` comes back, so what native
    code printed inside the block goes to /dev/null too."""
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield saved
    finally:
        flush_c_stdio()
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


@contextlib.contextmanager
def native_stdout_discarded_python_stdout_kept() -> Iterator[None]:
    """For a command's lifetime: descriptor 1 goes to /dev/null (native banners are lost), while Python's
    ``sys.stdout`` writes to a private duplicate of the real standard output (the JSON document). C's stdio
    is flushed before descriptor 1 comes back, so banners still in its buffer go to /dev/null, not out at exit."""
    sys.stdout.flush()
    saved_stdout = sys.stdout
    with _descriptor_discarded(STDOUT_FD) as real_stdout_fd:
        sys.stdout = os.fdopen(os.dup(real_stdout_fd), "w", closefd=True)
        try:
            yield
        finally:
            try:
                sys.stdout.flush()
                sys.stdout.close()
            finally:
                sys.stdout = saved_stdout


@contextlib.contextmanager
def native_stderr_discarded() -> Iterator[None]:
    """For the block: descriptor 2 goes to /dev/null, C's stdio flushed before it comes back (importing
    pybullet, whose build-time banner would otherwise be a second line beside a bad-input message)."""
    sys.stderr.flush()
    with _descriptor_discarded(STDERR_FD):
        yield


@contextlib.contextmanager
def native_output_discarded() -> Iterator[None]:
    """For the block: descriptors 1 and 2 both go to /dev/null (the EGL plugin's start-up lines, its GL
    strings and its farewell), C's stdio flushed before they come back."""
    sys.stdout.flush()
    with native_stderr_discarded(), _descriptor_discarded(STDOUT_FD):
        yield


def discard_native_stdout_for_good() -> None:
    """From now on, descriptor 1 goes to /dev/null (a worker process, which reports through its pool)."""
    sys.stdout.flush()
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, STDOUT_FD)
    os.close(devnull)
