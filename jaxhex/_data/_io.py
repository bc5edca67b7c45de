"""File output, always atomic (write to a temporary file in the same directory, then
rename), so an interrupted run never leaves a half-written file under the final name:
trajectories as CSV, arrays as NPZ, reports as strict JSON, figures in the format their
extension names. These are the helpers scripts use too (`jaxhex.atomic_path`,
`jaxhex.write_json`, `jaxhex.save_figure`)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

POSE_COLUMNS = ("x", "y", "z", "psi", "theta", "phi")


class OutputTransaction:
    """The outputs of one command, written as one transaction: inside
    `output_transaction()`, `atomic_path` (and so every writer here) leaves each
    finished file under its temporary name; `commit()` renames them all to their final
    names at the end, and leaving the block without a commit (an error, Ctrl-C) removes
    them, so either every output of the command exists or none was written."""

    def __init__(self) -> None:
        self.pending: dict[Path, Path] = {}  # final path -> finished temporary

    def add(self, tmp: Path, path: Path) -> None:
        old = self.pending.pop(path, None)
        if old is not None and old.exists():  # the same output written twice: keep the last
            old.unlink()
        self.pending[path] = tmp

    def commit(self) -> list[Path]:
        """Rename every finished temporary to its final name (in the order written)."""
        done = []
        while self.pending:
            path, tmp = next(iter(self.pending.items()))
            _replace(tmp, path)
            del self.pending[path]
            done.append(path)
        return done

    def discard(self) -> None:
        for tmp in self.pending.values():
            with contextlib.suppress(OSError):
                tmp.unlink()
        self.pending.clear()


def _replace(tmp: Path, path: Path) -> None:
    """`os.replace(tmp, path)`; an error names `path`, the file the user asked for, not
    the temporary."""
    try:
        os.replace(tmp, path)
    except OSError as e:
        raise OSError(e.errno, e.strerror, os.fspath(path)) from None


_TRANSACTIONS: list[OutputTransaction | None] = []


@contextlib.contextmanager
def output_transaction() -> Iterator[OutputTransaction]:
    """Collect the outputs written inside the block (see `OutputTransaction`); the
    caller calls `commit()` when the command has finished. Leaving the block without a
    commit removes every output written in it."""
    tx = OutputTransaction()
    _TRANSACTIONS.append(tx)
    try:
        yield tx
    finally:
        _TRANSACTIONS.pop()
        tx.discard()


@contextlib.contextmanager
def immediate_writes() -> Iterator[None]:
    """Inside an `output_transaction`, write files at once (each still atomically):
    for files that must survive an interruption, such as a sweep's saved chunks."""
    _TRANSACTIONS.append(None)
    try:
        yield
    finally:
        _TRANSACTIONS.pop()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success rename it to `path`.

    On an exception (or interruption) the temporary file is removed and `path` is
    left as it was. Inside an `output_transaction` the rename waits for the
    transaction's commit.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    tx = _TRANSACTIONS[-1] if _TRANSACTIONS else None
    try:
        yield tmp_path
        # mkstemp creates 0600; give the result the permissions a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        if tx is None:
            _replace(tmp_path, path)
        else:
            tx.add(tmp_path, Path(os.path.abspath(path)))
    finally:
        if tmp_path.exists() and (tx is None or tmp_path not in tx.pending.values()):
            tmp_path.unlink()


def _probe(directory: Path) -> str | None:
    """Why a file cannot be created in `directory` (None if it can): creates and
    removes a temporary file there, which is the only test that also holds for root, a
    read-only filesystem and an immutable directory."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".jaxhex-probe.", dir=directory)
    except OSError as e:
        return e.strerror or str(e)
    os.close(fd)
    os.unlink(tmp)
    return None


def check_outputs(
    outputs: Mapping[str, str | os.PathLike | None],
    inputs: Sequence[str | os.PathLike] = (),
    *,
    workdir: str | os.PathLike | None = None,
) -> None:
    """Check, before any computation, that every output (`{flag: path}`; None for an
    output not asked for) can be written: it resolves (symbolic links followed) to none
    of the `inputs` and to no other output, is not a directory or a special file, and a
    file can be created in its directory (or in its nearest existing ancestor, which
    must be a directory). `workdir`, a directory a computation saves into, must be a
    directory or not exist, be writable, and hold none of the outputs. Raises
    `OutputError` naming the flag, the path and the fix."""
    from .._base._errors import OutputError

    resolved = {}
    for p in inputs:
        if p is not None:
            resolved.setdefault(os.path.realpath(p), os.fspath(p))
    seen: dict[str, str] = {}
    for flag, path in outputs.items():
        if path is None:
            continue
        real = os.path.realpath(path)
        if real in resolved:
            raise OutputError(
                f"{flag} {path}: is the input {resolved[real]}; writing it would destroy the "
                "input. Give another output path"
            )
        if real in seen:
            raise OutputError(f"{flag} {path}: is also the {seen[real]} output; give two paths")
        seen[real] = flag
        target = Path(real)
        if target.is_dir():
            raise OutputError(
                f"{flag} {path}: is a directory; give a file name such as "
                f"{Path(path) / ('out' + (Path(path).suffix or '.out'))}"
            )
        if target.exists() and not target.is_file():
            raise OutputError(f"{flag} {path}: is not a regular file (a device or a pipe)")
        if target.is_file() and _read_only(target):
            raise OutputError(
                f"{flag} {path}: exists and is read-only; make it writable, remove it or give "
                "another path"
            )
        _check_directory(flag, path, target.parent)
    if workdir is not None:
        w = Path(os.path.realpath(workdir))
        if w.exists() and not w.is_dir():
            raise OutputError(
                f"--workdir {workdir}: is a file, not a directory; give a directory (it is "
                "created if missing)"
            )
        if os.fspath(w) in resolved:
            raise OutputError(f"--workdir {workdir}: is the input {resolved[os.fspath(w)]}")
        _check_directory("--workdir", workdir, w if w.exists() else w.parent)
        for flag, real in ((f, r) for r, f in seen.items()):
            if Path(real).parent == w:  # the workdir's files are the sweep's own state
                raise OutputError(
                    f"{flag} {outputs[flag]}: lies in --workdir {workdir}, whose files (chunks, "
                    "manifest) the computation writes and reads; put the output elsewhere"
                )


def _read_only(path: Path) -> bool:
    """An existing file its owner marked read-only (no write permission for anyone) or
    one this process may not write (`os.access`, which also sees an immutable file)."""
    return not (path.stat().st_mode & 0o222) or not os.access(path, os.W_OK)


def _check_directory(flag, path, directory: Path) -> None:
    from .._base._errors import OutputError

    while not directory.exists() and directory != directory.parent:
        directory = directory.parent
    if not directory.is_dir():
        raise OutputError(f"{flag} {path}: {directory} is not a directory")
    problem = _probe(directory)
    if problem:
        raise OutputError(
            f"{flag} {path}: cannot write in {directory} ({problem}); give a writable place"
        )


def read_input_bytes(path: Path, what: str, kind: str, error: type[Exception]) -> bytes:
    """The bytes of the input file `path` (a `what`, e.g. "record", whose file is a
    `kind` file, e.g. "CSV"): a missing file is `FileNotFoundError`, a directory or an
    unreadable file an `error` naming the file."""
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} not found: {path}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory; give the {what}'s {kind} file") from None
    except OSError as e:
        raise error(f"{path}: cannot read the {what}: {e.strerror}") from None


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


def json_ready(value: Any) -> Any:
    """`value` as plain JSON data: NumPy/JAX arrays and scalars become lists and numbers,
    tuples lists, paths strings, and non-finite floats `None` (JSON has no NaN or
    infinity; a strict parser rejects the `NaN`/`Infinity` tokens)."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if hasattr(value, "__array__") and not isinstance(value, str | bytes):
        arr = np.asarray(value)
        return json_ready(arr.tolist()) if arr.ndim else json_ready(arr.item())
    if isinstance(value, np.generic):
        return json_ready(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: str | os.PathLike, data: Any, *, indent: int | None = 1) -> Path:
    """Write `data` as strict JSON (`json_ready`: non-finite numbers become `null`)
    atomically; returns the path."""
    text = json.dumps(json_ready(data), indent=indent, allow_nan=False)
    with atomic_path(path) as tmp:
        tmp.write_text(text + "\n", encoding="utf-8")
    return Path(path)


FIGURE_FORMATS = ("png", "pdf", "svg")


def figure_format(path: str | os.PathLike) -> str:
    """The figure format named by `path`'s extension (`png`, `pdf`, `svg`); `ValueError`
    for any other."""
    ext = Path(path).suffix.lower().lstrip(".")
    if ext not in FIGURE_FORMATS:
        raise ValueError(
            f"{path}: a figure must end in {', '.join('.' + f for f in FIGURE_FORMATS)}"
        )
    return ext


def save_figure(fig, path: str | os.PathLike, *, dpi: int = 120, close: bool = True) -> Path:
    """Save a matplotlib figure atomically in the format of `path`'s extension (PNG, PDF
    or SVG), then close it (unless `close=False`); returns the path. Closing concerns
    pyplot's figures only (an object-API `Figure` is registered nowhere), so pyplot is
    not imported for it: importing it would choose a backend."""
    fmt = figure_format(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=fmt)
    if close and "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close(fig)
    return Path(path)
