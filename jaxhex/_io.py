"""File output: trajectories as CSV, written atomically (write to a temporary file in
the same directory, then rename), so an interrupted run never leaves a half-written
file under the final name."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

POSE_COLUMNS = ("x", "y", "z", "psi", "theta", "phi")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success rename it to `path`.

    On an exception (or interruption) the temporary file is removed and `path` is
    left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600; give the result the permissions a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_trajectory_csv(path: str | os.PathLike, ts, X) -> Path:
    """Write `t,x,y,z,psi,theta,phi` (s, m, rad) to `path` atomically.

    Raises `ValueError` (and writes nothing) if any value is not finite.
    """
    ts = np.asarray(ts, dtype=float)
    X = np.asarray(X, dtype=float)
    if X.shape != (ts.shape[0], 6):
        raise ValueError(
            f"write_trajectory_csv: X must have shape ({ts.shape[0]}, 6), got {X.shape}"
        )
    data = np.column_stack([ts, X])
    if not np.all(np.isfinite(data)):
        raise ValueError("write_trajectory_csv: refusing to write non-finite values")
    with atomic_path(path) as tmp:
        np.savetxt(
            tmp, data, delimiter=",", header="t," + ",".join(POSE_COLUMNS), comments="", fmt="%.10e"
        )
    return Path(path)


def read_trajectory_csv(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a file written by `write_trajectory_csv`: returns `(ts, X)`."""
    with open(path, encoding="utf-8") as f:
        header = f.readline().strip().split(",")
    if header != ["t", *POSE_COLUMNS]:
        raise ValueError(f"{path}: header must be t,{','.join(POSE_COLUMNS)}, got {header}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data[:, 0], data[:, 1:]


def save_npz(path: str | os.PathLike, **arrays) -> Path:
    """Write arrays to an `.npz` atomically and deterministically: the same arrays give
    the same bytes (fixed zip timestamps, sorted names), so a resumed computation can
    be compared byte for byte with an uninterrupted one. Object arrays are refused."""
    import zipfile

    path = Path(path)
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as zf:
            for name in sorted(arrays):
                arr = np.asarray(arrays[name])
                if arr.dtype == object:
                    raise ValueError(f"save_npz: {name} is an object array; refusing (no pickle)")
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                with zf.open(info, "w", force_zip64=True) as f:
                    np.lib.format.write_array(f, np.ascontiguousarray(arr), allow_pickle=False)
    return path


def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read an `.npz` written by `save_npz` (never unpickles)."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}
