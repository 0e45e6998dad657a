"""Search buffers and resident memory (issue 23 target 3): on a big grid the workspaces of
searches that touched more than a few pages are dropped, not pooled, so a process that
searches many different regions keeps no resident g for the union of them; measured in a
subprocess (VmRSS of /proc/self/status, Linux)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from biastar_ms_ros.planning.search import SearchGrid, search
from biastar_ms_ros.planning.search import search_grid as sgm

_CHILD = r"""
import json, sys
import numpy as np
from biastar_ms_ros.planning.search import SearchGrid, search

def rss_mib():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0

n = 2100  # (n + 2)^2 padded cells >= search_grid._BIG_GRID: g of 35 MiB per workspace
blocked = np.zeros((n, n), dtype=bool)
blocked[100:2000, 1000] = True  # a wall: the searches go around it
sg = SearchGrid.from_blocked(blocked)
rss = []
for i in range(12):  # bidirectional searches over different columns of the map
    c = 20 + 170 * i
    r = search(sg, (5, c), (2090, (c + 900) % 2000 + 50), algorithm="bidirectional")
    assert r.status == "ok", r.status
    del r
    rss.append(rss_mib())
print(json.dumps(rss))
"""


def test_searches_over_a_big_grid_keep_no_resident_union_of_regions() -> None:
    repo = Path(__file__).resolve().parents[3]
    out = subprocess.run([sys.executable, "-c", _CHILD], cwd=repo, capture_output=True,
                         text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    rss = json.loads(out.stdout.strip().splitlines()[-1])
    # Pooled, each search adds its touched g pages (about 1-3 MiB per search and side
    # here, ~20-40 MiB over the 12); dropped, the process stays flat after the first.
    # (a single search's own transients, e.g. a grown heap the allocator keeps, may show
    # for one sample: the median and the last sample are what would grow)
    assert float(np.median(rss[2:])) - rss[1] < 6.0 and rss[-1] - rss[1] < 6.0, rss


def test_small_grids_pool_their_workspaces() -> None:
    """Below the big-grid size the two workspaces of a bidirectional search go back to the
    pool with every g at 0 (the reset), and a big touched search on a big grid drops them."""
    sg = SearchGrid.from_blocked(np.zeros((60, 60), dtype=bool))
    r = search(sg, (0, 0), (59, 59), algorithm="bidirectional")
    assert r.status == "ok"
    assert len(sg._pool) == 2 and all(not ws.g.any() for ws in sg._pool)
    assert sg.size < sgm._BIG_GRID


_BAND_CHILD = r"""
import json
import numpy as np
from biastar_ms_ros.planning.search import SearchGrid, search

def vm(field):
    for line in open("/proc/self/status"):
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024.0

n = 3000
sg = SearchGrid.from_blocked(np.zeros((n, n), dtype=bool))
search(SearchGrid.from_blocked(np.zeros((40, 40), dtype=bool)), (0, 0), (39, 39))  # warm
out = {}
for algorithm in ("optimized", "astar"):
    base = vm("VmRSS")
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    r = search(sg, (0, 0), (n - 1, n - 1), algorithm=algorithm)
    assert r.status == "ok", r.status
    out[algorithm] = [vm("VmHWM") - base, int(r.expanded)]
    del r
print(json.dumps(out))
"""


def test_a_search_holds_only_the_pages_it_writes() -> None:
    """The g, slot index and mask buffers are zeroed normal pages (``pages.lazy_zeros``):
    a corner-to-corner search on an empty 3000 x 3000 grid (~3000 expansions along the
    diagonal) holds a band of 4 KiB pages, not the whole 69 MiB g.  With numpy's default
    (transparent huge pages asked for on arrays of 4 MiB and more) every 2 MiB region the
    band crosses was resident: about all of g, the slot index and the mask."""
    repo = Path(__file__).resolve().parents[3]
    out = subprocess.run([sys.executable, "-c", _BAND_CHILD], cwd=repo, capture_output=True,
                         text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    peaks = json.loads(out.stdout.strip().splitlines()[-1])
    g_mib = 3002 ** 2 * 8 / 2 ** 20  # one side's g
    for algorithm, (peak, expanded) in peaks.items():
        assert expanded < 10_000, peaks
        assert peak < 0.6 * g_mib, (algorithm, peaks)  # astar ~0.5: g, slot index, mask bands
