"""A fake plan clock for tests: :data:`biastar_ms_ros.planning.budget.clock` substituted by
one the test moves by events (a jump at a hook, or a fixed step per read) instead of sleeping,
so a test of a time limit does not depend on how fast the machine is."""
from __future__ import annotations

import threading
import time

from biastar_ms_ros.planning import budget


class FakeClock:
    """``time.perf_counter()`` plus an offset: :meth:`advance` jumps it; ``per_read`` seconds
    are added at every read (a plan's time then counts its budget polls, not wall time).
    Never goes back."""

    def __init__(self, per_read: float = 0.0) -> None:
        self.offset, self.per_read, self.reads = 0.0, float(per_read), 0
        self._lock = threading.Lock()

    def __call__(self) -> float:
        with self._lock:
            self.reads += 1
            self.offset += self.per_read
            return time.perf_counter() + self.offset

    def advance(self, seconds: float) -> None:
        with self._lock:
            self.offset += float(seconds)


def fake_clock(monkeypatch, per_read: float = 0.0) -> FakeClock:
    """Install a :class:`FakeClock` as the budget's clock for this test (undone after it)."""
    clock = FakeClock(per_read)
    monkeypatch.setattr(budget, "clock", clock)
    return clock
