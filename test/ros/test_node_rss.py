"""The planner node's memory when it says it is ready, before any map (issue 23 target 3:
<= 200 MiB): a real node process (``python -m biastar_ms_ros.ros.planner_node``, default
parameters), read from ``/proc/<pid>`` once its "planner ready" line is out.  It holds its
pipeline's kernels and no others' (no OSQP for the default minimum snap with the banded
solver), no matplotlib, and none of LLVM's code pages (released after the warm-up,
:mod:`biastar_ms_ros.planning.code_pages`).  Linux only (``/proc``)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path


REPO = Path(__file__).resolve().parents[2]


#: The bound the test holds the node to: issue 23's target.  Measured 160 MiB
#: (docs/performance.md); the whole warm-up instead of the pipeline's adds ~12 MiB and OSQP,
#: importing matplotlib ~25 MiB, keeping LLVM's code pages ~70 MiB.
READY_RSS_BOUND_MIB = 200.0


def _mapped(pid: int, needle: str) -> bool:
    return any(needle in line for line in Path(f"/proc/{pid}/maps").read_text().splitlines())


def _resident_kib(pid: int, library: str) -> int:
    total, inside = 0, False
    for line in Path(f"/proc/{pid}/smaps").read_text().splitlines():
        fields = line.split()
        if fields and not fields[0].endswith(":") and "-" in fields[0]:
            inside = len(fields) > 5 and Path(fields[5]).name == library
        elif inside and fields[0] == "Rss:":
            total += int(fields[1])
    return total


def _status_mib(pid: int, key: str) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024.0
    raise AssertionError(key)


def test_the_ready_node_holds_only_its_pipeline():
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "biastar_ms_ros.ros.planner_node"],
                            cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            if "planner ready" in line:
                ready.set()
        ready.set()  # ended

    threading.Thread(target=read, daemon=True).start()
    try:
        assert ready.wait(180.0) and proc.poll() is None, "".join(lines)
        pid = proc.pid
        rss = _status_mib(pid, "VmRSS")
        llvm_kib = _resident_kib(pid, "libllvmlite.so")
        osqp, mpl = _mapped(pid, "/osqp"), _mapped(pid, "/matplotlib")
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    text = "".join(lines)
    assert "compiled kernels ready in" in text, text
    assert not mpl, "matplotlib is loaded"
    assert not osqp, "OSQP is loaded although the default pipeline does not solve with it"
    assert llvm_kib < 8 * 1024, f"{llvm_kib} KiB of LLVM's pages resident"
    assert rss <= READY_RSS_BOUND_MIB, f"VmRSS {rss:.0f} MiB when ready"
