"""Where the planner node's fixed memory goes before any map (issue 23 target 3: <= 200
MiB): fresh processes, one per table, measured after each step from
``/proc/self/smaps_rollup`` and ``/proc/self/status``.

Columns: VmRSS (what ``rss_node.py`` and the target count), its anonymous part (the
process's own heap: Python objects, numba's records, LLVM's loaded code) and its file part
(mapped libraries' pages, shared with other processes and reclaimable), PSS (RSS with
shared pages divided among the processes mapping them: lower on a machine where other
numba processes run) and USS (pages only this process maps).

Tables:

1. ``steps``: the interpreter; rclpy; numpy; numba (loads llvmlite's ``libllvmlite.so``);
   numba's code generator (LLVM initialised, numba's runtime compiled); the first call of
   one cached kernel; the planning package (scipy's sparse, special and ndimage modules
   come with it); the node's modules; then the warm-up the planner node runs (its pipeline
   only, default parameters: :func:`~biastar_ms_ros.planning.warmup.warm_up` with the
   configuration), and the release of LLVM's code pages after it
   (:mod:`biastar_ms_ros.planning.code_pages`).
2. ``scopes``: the node's state when ready, four ways: the whole warm-up or the pipeline's,
   each with and without the release.
3. ``kernels`` (``--kernels``): every kernel signature the whole warm-up loads, loaded
   alone from the cache (``dispatcher.compile(signature)``) after the code generator is up,
   in a fresh process: its VmRSS and anonymous MiB.

Run with the numba cache warm (a first run compiles: the compiler's memory would show as
the kernels').

    python benchmarks/rss_fixed.py [--kernels]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

COMMON = r"""
import importlib, json, sys
def mem():
    d = {}
    for line in open("/proc/self/smaps_rollup"):
        p = line.split()
        if len(p) >= 3 and p[2] == "kB":
            d[p[0].rstrip(":")] = int(p[1]) / 1024.0
    return dict(rss=d["Rss"], anon=d["Anonymous"], file=d["Rss"] - d["Anonymous"], pss=d["Pss"],
                uss=d["Private_Clean"] + d["Private_Dirty"])
steps = []
def step(name, fn=None):
    if fn is not None:
        fn()
    steps.append((name, mem()))
def first_kernel():
    import numpy as np
    from biastar_ms_ros.planning.search.search_grid import _cells_kernel
    _cells_kernel(np.zeros(3, np.int64), 5, np.zeros((3, 2), np.int64))
def codegen():
    from numba.core.registry import cpu_target
    cpu_target.target_context.codegen()
"""

STEPS = COMMON + r"""
step("python")
step("rclpy", lambda: importlib.import_module("rclpy"))
step("numpy", lambda: importlib.import_module("numpy"))
step("numba (+ libllvmlite.so)", lambda: importlib.import_module("numba"))
step("numba's code generator (LLVM)", codegen)
step("first cached kernel call", first_kernel)
step("planning package (+ scipy)",
     lambda: importlib.import_module("biastar_ms_ros.planning.planner"))
step("planner node modules", lambda: importlib.import_module("biastar_ms_ros.ros.planner_node"))
from biastar_ms_ros.planning import warmup
from biastar_ms_ros.planning.planner import PlannerConfig
step("warm-up: the node's pipeline", lambda: warmup.warm_up(PlannerConfig()))
step("release LLVM's code pages", warmup.release_compiler_code_after_warm_up)
mods = sorted(m for m in ("scipy.sparse", "scipy.sparse.linalg", "scipy.special", "scipy.ndimage",
                          "scipy.linalg", "osqp", "matplotlib") if m in sys.modules)
print(json.dumps(dict(steps=steps, modules=mods)))
"""

SCOPE = COMMON + r"""
importlib.import_module("rclpy")
importlib.import_module("biastar_ms_ros.ros.planner_node")
from biastar_ms_ros.planning import warmup
from biastar_ms_ros.planning.planner import PlannerConfig
from biastar_ms_ros.ros.malloc import return_large_blocks_to_os
return_large_blocks_to_os()
whole, release = sys.argv[1] == "whole", sys.argv[2] == "release"
warmup.warm_up(None if whole else PlannerConfig())
if release:
    warmup.release_compiler_code_after_warm_up()
step(sys.argv[1] + (", released" if release else ""))
print(json.dumps(dict(steps=steps, osqp="osqp" in sys.modules)))
"""

LIST_KERNELS = r"""
import json, pickle, sys
from numba.core.registry import CPUDispatcher
from biastar_ms_ros.planning import warmup
warmup.warm_up()
out = []
for name, mod in sorted(sys.modules.items()):
    if name.startswith("biastar_ms_ros") and mod is not None:
        for attr, value in sorted(vars(mod).items()):
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == name:
                for sig in value.signatures:
                    out.append([name, attr, pickle.dumps(sig).hex()])
print(json.dumps(out))
"""

LOAD_KERNELS = COMMON + r"""
import importlib, pickle
codegen(); first_kernel()
rows = []
for name, attr, sig in json.loads(sys.stdin.read()):
    fn = getattr(importlib.import_module(name), attr)
    before = mem()
    fn.compile(pickle.loads(bytes.fromhex(sig)))
    after = mem()
    rows.append([f"{name.split('.', 2)[-1]}.{attr}", after["rss"] - before["rss"],
                 after["anon"] - before["anon"]])
print(json.dumps(rows))
"""


def child(code: str, *args: str, stdin: str | None = None):
    out = subprocess.run([sys.executable, "-c", code, *args], cwd=REPO, capture_output=True,
                         text=True, input=stdin, env={**os.environ, "PYTHONPATH": str(REPO)})
    if out.returncode != 0:
        raise SystemExit(out.stderr[-3000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def print_steps(title: str, steps) -> None:
    print(f"\n{title}")
    print("| step | VmRSS MiB | added | anon | file | PSS | USS |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    prev = 0.0
    for name, m in steps:
        print(f"| {name} | {m['rss']:.1f} | {m['rss'] - prev:+.1f} | {m['anon']:.1f} | "
              f"{m['file']:.1f} | {m['pss']:.1f} | {m['uss']:.1f} |")
        prev = m["rss"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kernels", action="store_true", help="also load each kernel alone")
    args = ap.parse_args(argv)
    got = child(STEPS)
    print_steps("Steps (one process)", got["steps"])
    print(f"\nmodules loaded: {', '.join(got['modules'])}")
    rows = []
    for whole in ("whole", "pipeline"):
        for release in ("keep", "release"):
            s = child(SCOPE, whole, release)
            rows.append((s["steps"][0][0] + (" (+ osqp)" if s["osqp"] else ""), s["steps"][0][1]))
    print_steps("The node's modules and warm-up, four ways (one process each)", rows)
    if args.kernels:
        kernels = child(LIST_KERNELS)
        loaded = child(LOAD_KERNELS, stdin=json.dumps(kernels))
        print(f"\nEach kernel signature loaded alone from the cache ({len(loaded)}; MiB)")
        print("| kernel | VmRSS | anon |\n|---|---:|---:|")
        for name, rss, anon in sorted(loaded, key=lambda r: -r[2]):
            print(f"| {name} | {rss:+.2f} | {anon:+.2f} |")
        print(f"| all ({len(loaded)}) | {sum(r[1] for r in loaded):+.1f} | "
              f"{sum(r[2] for r in loaded):+.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
