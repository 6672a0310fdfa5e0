"""Wait for a quiet machine before timing: the 2-over-1-worker speed-up means nothing on busy cores."""

from __future__ import annotations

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
