"""Benchmark: the memory the teacher's web page allocates for one upload.

Drives the page's app in-process (Starlette's test client, a fresh session of
``examples/task.yaml``) and measures, with Python's ``tracemalloc`` (which counts NumPy's
arrays), the peak allocation of one ``/api/add`` request for:

* ``largest``: the largest demonstration the limits admit, 200 000 samples with 32 joint
  positions over 599 s, as a compressed NPZ (read, validated, learned and logged);
* ``npz_bomb``: a compressed NPZ whose poses declare 10 million samples of zeros (refused);
* ``hdf5_bomb``: an HDF5 file whose datasets declare 10 million samples and were never
  written (refused). The page reads an HDF5 upload in a child process, which ``tracemalloc``
  does not see; ``hdf5_bomb_read`` is the peak of that read (``formats.read_demo``) in this
  process.

Prints a table and ends with one machine-readable line::

    largest_mb=<f> npz_bomb_mb=<f> hdf5_bomb_mb=<f> hdf5_bomb_read_mb=<f>

Run ``python benchmarks/upload_memory.py`` (about 10 s on 2 cores).
"""

from __future__ import annotations

import sys
import tempfile
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np
from starlette.testclient import TestClient

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from alpromp import formats as F  # noqa: E402
from alpromp import serve as S  # noqa: E402
from alpromp.store import Session, load_config  # noqa: E402
from test_formats import hdf5_bomb, npz_bomb  # noqa: E402  (the tests' own hostile files)


def largest_upload(path: Path) -> Path:
    """The largest demonstration the limits admit, as a compressed NPZ."""
    n = F.MAX_SAMPLES
    t = np.linspace(0.0, 599.0, n)
    poses = np.zeros((n, 7))
    poses[:, 0] = 0.5 + 0.1 * np.sin(t / 10.0)
    poses[:, 2] = 0.3
    poses[:, 4] = 1.0
    prefix = "demo_0000/"
    arrays = {"times": t, "poses": poses, "quat_order": np.array("wxyz"), "context": np.array([0.6, 0, 0])}
    arrays["joint_positions"] = np.zeros((n, F.MAX_JOINTS))
    np.savez_compressed(path, **{prefix + k: v for k, v in arrays.items()})
    return path


def peak_mb(call: Callable[[], object]) -> tuple[float, object]:
    """The peak allocation (MB) of ``call()`` and what it returned (or raised)."""
    tracemalloc.start()
    try:
        try:
            result: object = call()
        except F.DemoFormatError as exc:
            result = exc
        return tracemalloc.get_traced_memory()[1] / 1e6, result
    finally:
        tracemalloc.stop()


def upload(client: TestClient, path: Path) -> int:
    """The HTTP status of uploading ``path`` at the page."""
    files = {"file": (path.name, path.read_bytes())}
    return client.post("/api/add", files=files, headers={S.ACTION_HEADER: "1"}).status_code


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        Session.create(tmp / "sess", load_config(ROOT / "examples" / "task.yaml")).close()
        files = {
            "largest": largest_upload(tmp / "largest.npz"),
            "npz_bomb": npz_bomb(tmp / "bomb.npz", 10_000_000),
            "hdf5_bomb": hdf5_bomb(tmp / "bomb.h5", 10_000_000),
        }
        results = {}
        with TestClient(S.create_app(tmp / "sess"), base_url="http://127.0.0.1:8000") as client:
            print(f"{'upload':<10} {'file MB':>8} {'HTTP':>5} {'peak MB':>8}")
            for name, path in files.items():
                results[name], status = peak_mb(lambda path=path: upload(client, path))
                print(f"{name:<10} {path.stat().st_size / 1e6:8.2f} {status:5d} {results[name]:8.1f}")
        results["hdf5_bomb_read"], refusal = peak_mb(lambda: F.read_demo(files["hdf5_bomb"]))
        assert isinstance(refusal, F.DemoFormatError), refusal
        print(f"{'hdf5_bomb read in this process':<30} {results['hdf5_bomb_read']:8.1f} MB (refused)")
    print(" ".join(f"{k}_mb={v:.1f}" for k, v in results.items()))


if __name__ == "__main__":
    main()
