"""Timing commands as fresh processes, shared by the command-line benchmarks.

A teacher runs every ``alpromp`` command as a new process, so the benchmarks do too. The
environment is the caller's with one thread per BLAS (as the Makefile sets it) and without
``PYTHONDONTWRITEBYTECODE``: a user's Python caches the compiled modules after the first run,
and a benchmark that recompiled every module on every run would time the compiler.
"""

from __future__ import annotations

import os
import subprocess
import time
from dataclasses import dataclass

ENV = {
    **{k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"},
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}


@dataclass(frozen=True)
class Timing:
    """Wall times (s) of one run: until its first line of output, and until it exited."""

    first_line: float
    total: float


def timed_run(args: list[str]) -> Timing:
    """Run ``args`` as a new process; raises ``RuntimeError`` with its stderr if it fails."""
    start = time.perf_counter()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    proc.stdout.readline()
    first_line = time.perf_counter() - start
    _, stderr = proc.communicate()
    total = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed:\n{stderr}")
    return Timing(first_line, total)
