"""Atomic checkpoints: a directory of numpy arrays plus JSON metadata per saved step.

Layout: `<dir>/step_<n>/{arrays.npz, meta.json}` and `<dir>/LATEST` naming the newest
complete one. A checkpoint is written under a temporary name, fsynced and renamed into place,
then LATEST is replaced atomically, so a kill at any moment leaves the previous checkpoint
intact. Resume (`restore`) heals what a kill or a damaged file leaves: a LATEST naming nothing,
a newest checkpoint that cannot be read, temporary directories.
"""

import json
import os
import shutil
import tempfile
import zipfile

import numpy as np

from agents import files

# 2: the training state with the in-flight episodes, evaluation environments and replay
# sampling state (exact resume, agents.loop.Trainer.load_state). The only version this code
# reads.
FORMAT_VERSION = 2
TMP_PREFIX = ".step_"  # temporary directories of checkpoints being written


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used: corrupted, truncated or from an incompatible run."""


def tree_to_arrays(prefix, tree):
    """Flattens a pytree into {'<prefix>/<path>': np.ndarray}."""
    import jax  # deferred: readers of run files (agents.workdir, the study) import no JAX

    leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {f"{prefix}/{jax.tree_util.keystr(path)}": np.asarray(leaf) for path, leaf in leaves}


def arrays_to_tree(prefix, arrays, template):
    """Inverse of `tree_to_arrays`, shaped like `template`; checks every leaf's shape/dtype."""
    import jax  # deferred, as in tree_to_arrays

    paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    leaves = []
    for path, like in paths:
        key = f"{prefix}/{jax.tree_util.keystr(path)}"
        if key not in arrays:
            raise CheckpointError(
                f"checkpoint lacks {key!r}: it was written by an incompatible "
                "configuration or version"
            )
        value = arrays[key]
        like = np.asarray(like)
        if value.shape != like.shape or value.dtype != like.dtype:
            raise CheckpointError(
                f"checkpoint entry {key!r} has shape {value.shape} {value.dtype}, "
                f"this configuration needs {like.shape} {like.dtype}"
            )
        leaves.append(value)
    return jax.tree_util.tree_unflatten(treedef, leaves)


def _write_npz(path, arrays):
    with open(path, "xb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())


def _write_json(path, data):
    # A function of its own: tests/test_kill_safety.py kills a save at this point.
    files.write_json_atomic(path, data)


def saved_steps(directory):
    """Steps of the `step_<n>` directories in `directory`, newest first."""
    if not os.path.isdir(directory):
        return []
    return sorted(
        (
            int(n.split("_")[1])
            for n in os.listdir(directory)
            if n.startswith("step_") and n.split("_")[1].isdigit()
        ),
        reverse=True,
    )


def save(directory, step, arrays, meta, keep=2):
    """Writes checkpoint `step` (arrays: {name: ndarray}, meta: JSON-able) and prunes old ones.

    Files, the new directory and its parent are fsynced before LATEST moves, so LATEST never
    names a checkpoint that a crash of the machine (not only of the process) could lose.
    """
    os.makedirs(directory, exist_ok=True)
    final = os.path.join(directory, f"step_{int(step)}")
    tmp = tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{int(step)}.", dir=directory)
    try:
        _write_npz(os.path.join(tmp, "arrays.npz"), arrays)
        _write_json(
            os.path.join(tmp, "meta.json"),
            dict(meta, format_version=FORMAT_VERSION, step=int(step)),
        )
        files.fsync_dir(tmp)
        if os.path.exists(final):  # a checkpoint that was corrupt, being redone after a fall-back
            shutil.rmtree(final)
        files.replace_durably(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    files.write_text_atomic(os.path.join(directory, "LATEST"), os.path.basename(final))
    for old in saved_steps(directory)[keep:]:
        shutil.rmtree(os.path.join(directory, f"step_{old}"), ignore_errors=True)
    return final


def remove_temporaries(directory):
    """Removes partly written checkpoints (`.step_*` temporary directories, which a kill during
    `save` leaves behind; one can be as large as a checkpoint) and stray temporary files; returns
    their names. Only while holding the run's lock (agents.files.WorkdirLock)."""
    if not os.path.isdir(directory):
        return []
    removed = files.remove_temporaries(directory)
    for name in os.listdir(directory):
        if name.startswith(TMP_PREFIX):
            shutil.rmtree(os.path.join(directory, name), ignore_errors=True)
            removed.append(name)
    return sorted(removed)


def latest(directory):
    """Path of the newest checkpoint directory, or None if the directory holds none.

    The newest `step_<n>` directory is taken even when LATEST is missing or names one that is
    gone: a `step_<n>` name only appears by renaming a complete, fsynced checkpoint. Use
    `restore` to also fall back past a checkpoint that cannot be read.
    """
    steps = saved_steps(directory)
    return os.path.join(directory, f"step_{steps[0]}") if steps else None


def restore(directory, warn=None):
    """The newest readable checkpoint -> (path, arrays, meta), or None if there is none.

    A checkpoint that cannot be read (truncated, corrupted) is renamed `step_<n>.corrupt`
    (kept for inspection, no longer a candidate) and the next older one is tried, with a
    message to `warn` (callable(str)). CheckpointError when checkpoints exist but none is
    readable.
    """
    pointer = os.path.join(directory, "LATEST")
    named = None
    if os.path.exists(pointer):
        with open(pointer) as f:
            named = f.read().strip()
    steps = saved_steps(directory)
    if named and not os.path.isdir(os.path.join(directory, named)) and warn is not None:
        warn(
            f"{pointer} names {named!r}, which does not exist (a kill during a save); "
            + (f"using the newest complete checkpoint step_{steps[0]}" if steps else "")
        )
    errors = []
    for step in steps:
        path = os.path.join(directory, f"step_{step}")
        try:
            arrays, meta = load(path)
        except CheckpointError as e:
            errors.append(str(e))
            if meta_format_mismatch(e):
                raise
            aside = f"{path}.corrupt"
            shutil.rmtree(aside, ignore_errors=True)
            os.replace(path, aside)
            if warn is not None:
                warn(f"{e}; moved it to {aside} (delete it to free the space), trying an older one")
            continue
        if os.path.basename(path) != named:
            files.write_text_atomic(pointer, os.path.basename(path))
        return path, arrays, meta
    if errors:
        raise CheckpointError(
            f"no readable checkpoint in {directory}: " + "; ".join(errors) + ". Use a fresh "
            "--workdir, or delete this run's checkpoints/, log.csv, policy.npz and summary.json "
            "to restart it from step 0"
        )
    return None


def meta_format_mismatch(error):
    """Whether a CheckpointError from `load` is a format-version mismatch (a readable checkpoint
    of another code version: falling back to an older one would not help)."""
    return "format version" in str(error)


def load(path):
    """Reads a checkpoint -> (arrays dict, meta dict); CheckpointError if it is unreadable."""
    try:
        with open(os.path.join(path, "meta.json")) as f:
            meta = json.load(f)
        with np.load(os.path.join(path, "arrays.npz"), allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, json.JSONDecodeError, EOFError) as e:
        raise CheckpointError(f"checkpoint {path} is corrupted or truncated ({e})") from e
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {path} has format version {meta.get('format_version')},"
            f" this code reads version {FORMAT_VERSION} only"
        )
    return arrays, meta
