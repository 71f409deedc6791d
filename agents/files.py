"""Atomic file writes: a kill mid-write leaves the previous file, never a truncated one."""

import json
import os


def write_text_atomic(path, text):
    """Writes `text` to `path` via a temporary file, fsync and rename."""
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json_atomic(path, data, **dump_kwargs):
    """`json.dumps(data, indent=1, **dump_kwargs)` written with `write_text_atomic`."""
    write_text_atomic(path, json.dumps(data, indent=1, **dump_kwargs))
