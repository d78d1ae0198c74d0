"""Benchmark: command-line start-up.

Times, as fresh processes (best and median of ``--repeat`` runs), ``alpromp --help``,
``alpromp session status S`` and ``alpromp session next S`` (with its picture, and with
``--no-png``) on a small session of 5 simulated demonstrations, beside the interpreter's own
start-up (``python -c pass``) measured in the same run; ``next_proposal`` is the time until
``session next`` has printed its proposal (the picture is finished after it). Also lists the
slowest imports of ``alpromp session status`` (``python -X importtime``). The last line is
machine-readable::

    help_s=<f> status_s=<f> next_s=<f> next_proposal_s=<f> next_no_png_s=<f> python_s=<f>

Run ``python benchmarks/cli_startup.py`` (half a minute).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from _processes import ENV, timed_run

os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parents[1]


def wall_times(args: list[str], repeat: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall times (s) of ``args`` as new processes: until the first line of output, and in all."""
    runs = [timed_run(args) for _ in range(repeat)]
    return np.array([r.first_line for r in runs]), np.array([r.total for r in runs])


def small_session(path: Path) -> None:
    """A session of 5 demonstrations of the simulated teacher, one proposal after another."""
    from alpromp.sim import InfeasibleContextError, Teacher
    from alpromp.store import Session, load_config

    teacher = Teacher(seed=0)
    with Session.create(path, load_config(ROOT / "examples" / "task.yaml")) as s:
        while s.count("demonstration") < 5:
            context = s.next()[0]
            try:
                s.add(teacher.demonstrate(context), context=context)
            except InfeasibleContextError:
                s.infeasible(context)


def slowest_imports(args: list[str], n: int = 8) -> list[tuple[float, str]]:
    """The ``n`` top-level imports with the largest cumulative time (s) in ``args``."""
    cmd = [sys.executable, "-X", "importtime", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV)
    rows = []
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cumulative, name = (part.strip() for part in line.removeprefix("import time:").split("|"))
        if cumulative.isdigit() and name.count(".") <= 1 and not name.startswith(" "):
            rows.append((int(cumulative) / 1e6, name))
    return sorted(rows, reverse=True)[:n]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    cli = [sys.executable, "-m", "alpromp.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        session = Path(tmp) / "small"
        small_session(session)
        png = str(Path(tmp) / "next.png")
        commands = {
            "python": [sys.executable, "-c", "pass"],
            "help": [*cli, "--help"],
            "status": [*cli, "session", "status", str(session)],
            "next": [*cli, "session", "next", str(session), "--png", png],
            "next_no_png": [*cli, "session", "next", str(session), "--no-png"],
        }
        timings = {name: wall_times(cmd, args.repeat) for name, cmd in commands.items()}
        imports = slowest_imports(["-m", "alpromp.cli", "session", "status", str(session)])
    results = {name: total for name, (_, total) in timings.items()}
    results["next_proposal"] = timings["next"][0]  # the proposal is printed before the picture is done
    print(f"{'command':14s} {'best':>7s} {'median':>7s}  (s, {args.repeat} runs each)")
    for name, t in results.items():
        print(f"{name:14s} {t.min():7.3f} {np.median(t):7.3f}")
    print("slowest imports of `session status` (cumulative s):")
    for seconds, name in imports:
        print(f"  {seconds:6.3f}  {name}")
    best = {name: float(t.min()) for name, t in results.items()}
    print(
        f"help_s={best['help']:.3f} status_s={best['status']:.3f} next_s={best['next']:.3f} "
        f"next_proposal_s={best['next_proposal']:.3f} next_no_png_s={best['next_no_png']:.3f} "
        f"python_s={best['python']:.3f}"
    )


if __name__ == "__main__":
    main()
