"""The node processes' malloc set-up (issue 23 target 3): blocks of a megabyte and more are
mmap'd, so map-sized arrays go back to the OS when freed; measured in a subprocess (VmRSS,
Linux, glibc)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# glibc's dynamic threshold: freeing a 24 MiB mmap'd block raises it to 24 MiB, so the 8 MiB
# arrays after it come from the heap; freed below the heap's top they stay resident.
CHILD = r"""
import json, sys
import numpy as np
from biastar_ms_ros.ros.malloc import return_large_blocks_to_os

def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0

ok = return_large_blocks_to_os()
big = np.ones(3 << 20)  # 24 MiB
del big
before = rss()
arrays = [np.ones(1 << 20) for _ in range(12)]  # 12 x 8 MiB, written
last = arrays.pop()
del arrays
print(json.dumps(dict(ok=ok, held=rss() - before)))
"""


def test_freed_map_sized_arrays_leave_the_process() -> None:
    """In a subprocess of its own: the pytest process keeps glibc's default behaviour."""
    out = subprocess.run([sys.executable, "-c", CHILD], cwd=REPO, capture_output=True,
                         text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    m = json.loads(out.stdout.strip().splitlines()[-1])
    assert m["ok"]
    # mmap'd, the 11 freed arrays are unmapped: only the one kept (8 MiB) stays; from the
    # heap (glibc's default) about 96 MiB stay resident
    assert m["held"] < 8 + 6, m
