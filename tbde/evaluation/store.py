"""The files of a sweep folder that survive ``kill -9``: CSV rows appended whole, rewrites that are atomic,
a reader that drops a line cut short, and the folder lock that dies with its process.

A kill can stop a write midway (a short ``write``, or a row split over two buffered writes), leaving a prefix
of the bytes on disk: the text after the last newline is therefore never a row. Every rewrite goes to a
temporary file renamed over the old one, so a kill during it leaves the old file or the new one, never half.
"""

from __future__ import annotations

import csv
import errno
import fcntl
import io
import os
import pathlib
from collections.abc import Iterable


class SweepError(ValueError):
    """A sweep that cannot run as configured; raised before any episode."""


def read_rows(path: pathlib.Path, columns: list[str]) -> list[dict]:
    """Rows of a CSV we wrote, in file order, as text. A line that is not a whole row is dropped (its episode
    runs again): the last one cut short by a kill (no newline yet), and any line with a missing or empty
    field among ``columns``, a field too many, or NUL bytes (a crash of the machine can leave those)."""
    path = pathlib.Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    lines = [_fields(line) for line in data[: data.rfind(b"\n") + 1].split(b"\n")[:-1]]
    if not lines or lines[0] is None:
        return []
    header, rows = lines[0], []
    for fields in lines[1:]:
        if fields is None or len(fields) != len(header):
            continue
        row = dict(zip(header, fields, strict=True))
        if all(row.get(c) not in (None, "") for c in columns):
            rows.append(row)
    return rows


def _fields(line: bytes) -> list[str] | None:
    """The fields of one CSV line (csv ends its lines with \\r\\n), None if it is no line of ours."""
    line = line[:-1] if line.endswith(b"\r") else line
    if b"\x00" in line:
        return None
    try:
        return next(csv.reader([line.decode("utf-8", errors="replace")], strict=True), [])
    except csv.Error:
        return None


def write_rows(path: pathlib.Path, columns: list[str], rows: Iterable[dict], mode: str) -> None:
    """``mode="a"``: append ``rows`` (a header first if the file is new or empty), flushed to the disk before
    returning. ``mode="w"``: replace the file by ``rows`` atomically (a temporary file, then a rename)."""
    path = pathlib.Path(path)
    if mode == "w":
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
        write_text(path, text.getvalue())
        return
    if mode != "a":
        raise ValueError(f"write_rows mode must be 'a' or 'w', got {mode!r}")
    new = not path.exists() or path.stat().st_size == 0
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        if new:
            writer.writeheader()
        writer.writerows(rows)
        _sync(f)


def write_text(path: pathlib.Path, text: str) -> None:
    """``path.write_text(text)``, atomically (a temporary file, then a rename)."""
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("w", newline="") as f:
            f.write(text)
            _sync(f)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    _sync_dir(path.parent)


def _sync(f) -> None:
    # kill -9 loses nothing the kernel has; fsync also keeps the rows through a crash of the machine
    f.flush()
    os.fsync(f.fileno())


def _sync_dir(folder: pathlib.Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot sync a directory
        pass
    finally:
        os.close(fd)


class FolderLock:
    """A held ``out/.lock``: a POSIX record lock, which the kernel drops when the process ends however it
    ends (a ``kill -9`` leaves the file but no lock), and which forked pool workers do not inherit."""

    def __init__(self, path: pathlib.Path, fd: int):
        self.path, self._fd = path, fd

    def release(self) -> None:
        if self._fd is None:
            return
        self.path.unlink(missing_ok=True)
        os.close(self._fd)  # closing drops the lock
        self._fd = None

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def claim_folder(out: pathlib.Path, command: str = "tbde-eval") -> FolderLock:
    """Claim ``out`` for this process: two sweeps appending to one results.csv would duplicate rows. The
    lock file holds the owner's pid for the message; a lock file whose process is gone (killed) is free."""
    lock = pathlib.Path(out) / ".lock"
    for _ in range(10):
        fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            owner = os.pread(fd, 32, 0).decode(errors="replace").strip()
            os.close(fd)
            if err.errno not in (errno.EACCES, errno.EAGAIN):  # e.g. ENOLCK: a file system without locks
                raise SweepError(f"cannot lock {lock} ({err}); use an out= folder on a local disk") from err
            raise SweepError(f"{out} is being written by another {command} (pid {owner or '?'}); wait for it "
                             f"or use another out= folder") from None
        try:  # the owner may have released (removed) the file between our open and our lock
            current = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            current = False
        if not current:
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        return FolderLock(lock, fd)
    raise SweepError(f"could not claim {out} ({lock})")
