"""What the warm-up tests run in a fresh interpreter: :data:`SIGNATURES`, the head of a probe
script (its imports and ``signatures()``: the compiled signatures of every numba dispatcher
of the package loaded so far, by qualified name), and :func:`run_python`, which runs one."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

SIGNATURES = r'''
import json, sys
import numpy as np
from numba.core.registry import CPUDispatcher


def signatures():
    out = {}
    for name, mod in list(sys.modules.items()):
        if name.startswith("biastar_ms_ros") and mod is not None:
            for value in list(vars(mod).values()):
                if isinstance(value, CPUDispatcher):
                    fn = value.py_func
                    out[f"{fn.__module__}.{fn.__qualname__}"] = len(value.signatures)
    return out

'''


def run_python(code: str, *args: str) -> str:
    """The last line ``code`` prints, run by this interpreter in a fresh process from the
    repository (``args`` its argv); asserts it exits 0 (600 s at most)."""
    out = subprocess.run([sys.executable, "-c", code, *args], cwd=REPO, capture_output=True,
                         text=True, timeout=600, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout.strip().splitlines()[-1]
