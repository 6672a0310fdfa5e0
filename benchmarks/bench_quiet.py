"""Wait for a quiet machine before timing: the 2-over-1-worker speed-up means nothing on busy cores."""

from __future__ import annotations

import argparse
import os
import time


def wait_for_quiet(max_load: float, timeout_s: float, poll_s: float = 5.0) -> float:
    """Block until the 1-minute load average is below ``max_load`` or ``timeout_s`` passed; return it."""
    deadline = time.monotonic() + timeout_s
    load = os.getloadavg()[0]
    while load >= max_load and time.monotonic() < deadline:
        time.sleep(poll_s)
        load = os.getloadavg()[0]
    return load


def add_quiet_load_option(parser: argparse.ArgumentParser) -> None:
    """The ``--quiet-load L`` option every timing benchmark shares (see :func:`wait_if_asked`)."""
    parser.add_argument("--quiet-load", type=float, default=None, metavar="L",
                        help="first wait (up to 10 min) until the 1-minute load average is below L")


def wait_if_asked(args: argparse.Namespace, timeout_s: float = 600.0) -> None:
    """With ``--quiet-load``, wait for a quiet machine and print the load average it starts at."""
    if args.quiet_load is not None:
        print(f"load average {wait_for_quiet(args.quiet_load, timeout_s):.2f} when starting")
