"""Smoke tests of the examples gallery: every ``examples/*.py`` runs, draws and says what it shows.

Each example runs as a user would run it, in a subprocess with ``--out`` a fresh folder; it must
exit cleanly and write non-trivial PNG figures. The examples listed in ``CHECKS`` also print one
number that could come out wrong (conditioning shrinks the variance, the loop lowers the Greatest
Mahalanobis Distance, ...), checked here. An example not listed (e.g. a new one) gets the
generic checks.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from alpromp import formats as F

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def run_example(path: Path, out: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    env.update(MUJOCO_GL="egl", MPLBACKEND="Agg")
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # as the Makefile
        env.setdefault(var, "1")
    out.mkdir(exist_ok=True)
    proc = subprocess.run(
        [sys.executable, str(path), "--out", str(out)],
        cwd=out,  # nothing may depend on the working directory
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert proc.returncode == 0, f"{path.name} failed:\n{proc.stdout}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr
    return proc


def numbers(pattern: str, text: str) -> list[float]:
    """The groups of the one match of ``pattern`` in ``text``, as floats."""
    match = re.search(pattern, text)
    assert match is not None, f"{pattern!r} not in the output:\n{text}"
    return [float(g) for g in match.groups()]


def check_conditioning(stdout: str, out: Path) -> None:
    before, after = numbers(r"before=(\S+) after=(\S+)", stdout)
    assert after < 0.01 * before  # a 1 mm via-point, centimetres of spread before


def check_library(stdout: str, out: Path) -> None:
    assert "each of one grasp family: True" in stdout, stdout
    assert numbers(r"ProMPs: (\d+),", stdout)[0] >= 2  # top and side grasps


def check_loop(stdout: str, out: Path) -> None:
    n_demos, _, n_promps = numbers(r"demonstrations: (\d+), infeasible: (\d+), ProMPs: (\d+)", stdout)
    first, last = numbers(r"first=(\S+) last=(\S+)", stdout)
    assert n_demos == 10 and n_promps >= 1 and last < first


def check_teaching(stdout: str, out: Path) -> None:
    n_demos, n_infeasible, n_promps = numbers(
        r"demonstrations: (\d+), infeasible: (\d+), ProMPs: (\d+)", stdout
    )
    assert n_demos + n_infeasible == 5 and 1 <= n_promps <= n_demos
    plan = F.read_csv(out / "teach_plan.csv")
    assert plan.n_samples > 10 and np.allclose(plan.context, [0.6, 0.1, 0.3])
    confidence = numbers(r"confidence (\S+)", stdout)[0]
    assert plan.metadata["confidence"] == pytest.approx(confidence, rel=1e-2)


def check_rosbag(stdout: str, out: Path) -> None:
    assert numbers(r"largest difference from the recorded demonstration (\S+)", stdout)[0] < 1e-9
    assert (out / "demo_bag" / "metadata.yaml").is_file()


def check_custom_strategy(stdout: str, out: Path) -> None:
    assert "lowest_mixture_density" in stdout.split("registered strategies:")[1], stdout
    pattern = r"{}: max Greatest Mahalanobis Distance (\S+)"
    for name in ("greatest_mahalanobis", "lowest_mixture_density"):  # each learner learned
        assert 0 < numbers(pattern.format(name), stdout)[0] < 20  # before any demonstration: inf


def check_custom_context_type(stdout: str, out: Path) -> None:
    first, last = numbers(r"first=(\S+) last=(\S+)", stdout)
    assert 0 < first < last <= 1  # the side placements of the high shelves are learned
    assert "a session of type place-target (x, y, z): taught at x=" in stdout, stdout


#: example file name -> (figures it writes, check of its printed result)
CHECKS: dict[str, tuple[tuple[str, ...], Callable[[str, Path], None]]] = {
    "plot_promp_conditioning.py": (("promp_conditioning.png",), check_conditioning),
    "plot_library.py": (("library.png",), check_library),
    "active_learning_loop.py": (("active_loop.png",), check_loop),
    "teach_with_your_robot.py": (("teach_next.png",), check_teaching),
    "read_rosbag.py": (("rosbag.png",), check_rosbag),
    "custom_strategy.py": (("custom_strategy.png",), check_custom_strategy),
    "custom_context_type.py": (("custom_context_type.png",), check_custom_context_type),
}


def check_png(path: Path) -> None:
    assert path.stat().st_size > 5_000, path
    image = matplotlib.image.imread(path)
    assert image.shape[0] >= 200 and image.shape[1] >= 200, (path, image.shape)
    assert np.ptp(image[..., :3]) > 0.5, path  # a drawing, not a blank canvas


def test_there_are_examples():
    assert set(CHECKS) <= {p.name for p in EXAMPLES}


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs_and_draws(path: Path, tmp_path: Path):
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
    assert doc and doc.splitlines()[0].endswith("."), f"{path.name}: the docstring's first line is the title"
    proc = run_example(path, tmp_path)
    figures, check = CHECKS.get(path.name, ((), None))
    for name in figures:
        assert (tmp_path / name).is_file(), f"{path.name} did not write {name}"
    written = sorted(tmp_path.rglob("*.png"))
    assert written, f"{path.name} wrote no figure to --out"
    for png in written:
        check_png(png)
    if check is not None:
        check(proc.stdout, tmp_path)


def test_teaching_example_resumes_its_session(tmp_path: Path):
    """Run twice on one folder: the second run carries on in the same durable session."""
    script = ROOT / "examples" / "teach_with_your_robot.py"
    run_example(script, tmp_path)
    proc = run_example(script, tmp_path)
    n_demos, n_infeasible = numbers(r"demonstrations: (\d+), infeasible: (\d+)", proc.stdout)
    assert n_demos + n_infeasible == 10


def test_gallery_index_lists_every_example():
    index = (ROOT / "examples" / "README.md").read_text(encoding="utf-8")
    for path in EXAMPLES:
        assert f"({path.name})" in index, f"examples/README.md does not link {path.name}"
    for image in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", index):
        assert (ROOT / "examples" / image).resolve().is_file(), image
