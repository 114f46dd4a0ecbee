"""Waiting on a device thread in tests: poll a condition up to a generous deadline, never
sleep a fixed time and hope (a loaded machine connects, times out and reconnects late)."""

import time
from collections.abc import Callable

#: Long enough for a machine several times slower than this one; a condition that holds
#: returns as soon as it does, so only a failing test waits this long.
DEADLINE_S = 20.0


def wait_until(condition: Callable[[], object], timeout_s: float = DEADLINE_S, every_s: float = 0.01) -> bool:
    """Whether ``condition()`` became true before ``timeout_s`` passed."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() >= deadline:
            return False
        time.sleep(every_s)
    return True
