"""Atomic file writes and the run-directory lock.

Atomic writes: a kill mid-write leaves the previous file, never a truncated one. Every
temporary name is unique to its writer (pid + random suffix), so two writers never share one.

`WorkdirLock`: one process at a time per run directory (training or evaluation), held with
`fcntl.flock`, so the OS releases it when the holder dies, however it dies.
"""

import contextlib
import errno
import fcntl
import json
import math
import os
import secrets
import shutil
from collections.abc import Mapping

TMP_SUFFIX = ".tmp"
LOCK_FILE = ".lock"


def temp_path(path, suffix=TMP_SUFFIX):
    """A fresh temporary name beside `path`: `<path>.<pid>.<random><suffix>`."""
    return f"{path}.{os.getpid()}.{secrets.token_hex(4)}{suffix}"


def fsync_dir(directory):
    """Makes a rename or creation inside `directory` durable (a no-op where unsupported)."""
    try:
        fd = os.open(directory or ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot fsync a directory; the rename is still atomic
    finally:
        os.close(fd)


def replace_durably(tmp, path):
    """`os.replace(tmp, path)`, then fsync of the directory so the new name survives a crash."""
    os.replace(tmp, path)
    fsync_dir(os.path.dirname(os.path.abspath(path)))


@contextlib.contextmanager
def _atomic_open(path, mode, suffix=TMP_SUFFIX):
    """A new file (opened with `mode`, 'x' or 'xb') that replaces `path` durably when the block
    ends; if the block raises, the temporary file is removed and `path` is untouched."""
    tmp = temp_path(path, suffix=suffix)
    try:
        with open(tmp, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        replace_durably(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise


def write_text_atomic(path, text):
    """Writes `text` to `path` via a unique temporary file, fsync and rename."""
    with _atomic_open(path, "x") as f:
        f.write(text)


def write_npz_atomic(path, arrays, compressed=False):
    """Writes numpy `arrays` to `path` (.npz) via a unique temporary file, fsync and rename."""
    import numpy as np  # deferred: the rest of this module needs no numpy

    with _atomic_open(path, "xb", suffix=TMP_SUFFIX + ".npz") as f:
        (np.savez_compressed if compressed else np.savez)(f, **arrays)


def write_json_atomic(path, data, **dump_kwargs):
    """`json.dumps(data, indent=1, **dump_kwargs)` written with `write_text_atomic`: the one
    atomic JSON writer of the project."""
    write_text_atomic(path, json.dumps(data, indent=1, **dump_kwargs))


def to_json_types(value, nonfinite_as_none=False):
    """A copy of `value` that json can write: mappings (keys as str), lists and tuples
    recursively, numpy arrays and scalars as Python values. With `nonfinite_as_none`, NaN and
    inf become None, for strict JSON (`allow_nan=False`) that other languages can read."""
    if isinstance(value, Mapping):
        return {str(k): to_json_types(v, nonfinite_as_none) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_json_types(v, nonfinite_as_none) for v in value]
    if hasattr(value, "tolist"):  # numpy (and JAX) arrays and scalars
        value = value.tolist()
        if isinstance(value, list):
            return to_json_types(value, nonfinite_as_none)
    if nonfinite_as_none and isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def read_json(path):
    """The JSON data in `path`, or None when it is missing or unreadable (a run file that a
    reader can do without: its writer rewrites it)."""
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _remove_quietly(path):
    try:
        if os.path.isdir(path):
            shutil.rmtree(path, ignore_errors=True)
        else:
            os.remove(path)
    except OSError:
        pass


def remove_temporaries(directory):
    """Removes the temporaries a killed writer left in `directory` (not recursive); returns their
    names. Call it only while holding the directory's `WorkdirLock`: another live writer's
    temporaries look the same."""
    if not os.path.isdir(directory):
        return []
    removed = []
    for name in os.listdir(directory):
        # <name>.<pid>.<hex8>.tmp[.npz]: the names temp_path makes.
        stem = name[: -len(".npz")] if name.endswith(".npz") else name
        if not stem.endswith(TMP_SUFFIX):
            continue
        parts = stem[: -len(TMP_SUFFIX)].rsplit(".", 2)
        unique = len(parts) == 3 and parts[1].isdigit() and len(parts[2]) == 8
        if unique:
            _remove_quietly(os.path.join(directory, name))
            removed.append(name)
    return sorted(removed)


class WorkdirBusy(RuntimeError):
    """Another live process holds the run directory's lock."""


_HELD = {}  # realpath of a lock file -> [fd, depth]: re-entrant within one process


class WorkdirLock:
    """Exclusive lock on a run directory for the life of the `with` block (or the process).

    Re-entrant within a process (a study job holds it around training and evaluation, and
    training takes it again); a second process gets `WorkdirBusy` naming the holder's PID at
    once, never a wait. The lock file (`<workdir>/.lock`) holds the holder's PID; it is left
    in place on release, since deleting it would race with a process opening it.
    """

    def __init__(self, workdir):
        self.workdir = os.fspath(workdir)
        self.path = os.path.join(self.workdir, LOCK_FILE)
        self._key = None

    def acquire(self):
        os.makedirs(self.workdir, exist_ok=True)
        key = os.path.realpath(self.path)
        if key in _HELD:
            _HELD[key][1] += 1
            self._key = key
            return self
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            holder = read_lock_holder(self.workdir)
            raise WorkdirBusy(
                f"{self.workdir} is in use by another process (pid "
                f"{holder if holder is not None else 'unknown'}, holder of {self.path}); "
                "wait for it to finish or stop it, then rerun"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        os.fsync(fd)
        _HELD[key] = [fd, 1]
        self._key = key
        return self

    def release(self):
        if self._key is None:
            return
        entry = _HELD.get(self._key)
        self._key, key = None, self._key
        if entry is None:
            return
        entry[1] -= 1
        if entry[1] == 0:
            del _HELD[key]
            os.close(entry[0])  # closing the descriptor drops the flock

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def read_lock_holder(workdir):
    """The PID written in `<workdir>/.lock` (the last holder's; it may have ended), or None."""
    try:
        with open(os.path.join(os.fspath(workdir), LOCK_FILE)) as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None
