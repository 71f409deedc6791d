"""Atomic checkpoints: a directory of numpy arrays plus JSON metadata per saved step.

Layout: `<dir>/step_<n>/{arrays.npz, meta.json}` and `<dir>/LATEST` naming the newest
complete one. A checkpoint is written under a temporary name and renamed into place, then
LATEST is replaced atomically, so a kill at any moment leaves the previous checkpoint intact.
"""

import json
import os
import shutil
import tempfile
import zipfile

import jax
import numpy as np

from agents import files

FORMAT_VERSION = 1


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used: corrupted, truncated or from an incompatible run."""


def tree_to_arrays(prefix, tree):
    """Flattens a pytree into {'<prefix>/<path>': np.ndarray}."""
    leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {f"{prefix}/{jax.tree_util.keystr(path)}": np.asarray(leaf) for path, leaf in leaves}


def arrays_to_tree(prefix, arrays, template):
    """Inverse of `tree_to_arrays`, shaped like `template`; checks every leaf's shape/dtype."""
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


def save(directory, step, arrays, meta, keep=2):
    """Writes checkpoint `step` (arrays: {name: ndarray}, meta: JSON-able) and prunes old ones."""
    os.makedirs(directory, exist_ok=True)
    final = os.path.join(directory, f"step_{int(step)}")
    tmp = tempfile.mkdtemp(prefix=f".step_{int(step)}.", dir=directory)
    np.savez(os.path.join(tmp, "arrays.npz"), **arrays)
    with open(os.path.join(tmp, "meta.json"), "w") as f:
        json.dump(dict(meta, format_version=FORMAT_VERSION, step=int(step)), f, indent=1)
    if os.path.exists(final):
        shutil.rmtree(final)
    os.replace(tmp, final)
    files.write_text_atomic(os.path.join(directory, "LATEST"), os.path.basename(final))
    steps = sorted(
        (
            int(n.split("_")[1])
            for n in os.listdir(directory)
            if n.startswith("step_") and n.split("_")[1].isdigit()
        ),
        reverse=True,
    )
    for old in steps[keep:]:
        shutil.rmtree(os.path.join(directory, f"step_{old}"), ignore_errors=True)
    return final


def latest(directory):
    """Path of the newest complete checkpoint, or None if the directory holds none."""
    pointer = os.path.join(directory, "LATEST")
    if not os.path.exists(pointer):
        return None
    with open(pointer) as f:
        name = f.read().strip()
    path = os.path.join(directory, name)
    if not os.path.isdir(path):
        raise CheckpointError(
            f"{pointer} names {name!r}, which does not exist; the checkpoint "
            f"directory {directory} was modified by hand"
        )
    return path


def load(path):
    """Reads a checkpoint -> (arrays dict, meta dict); CheckpointError if it is unreadable."""
    try:
        with open(os.path.join(path, "meta.json")) as f:
            meta = json.load(f)
        with np.load(os.path.join(path, "arrays.npz"), allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, json.JSONDecodeError, EOFError) as e:
        raise CheckpointError(
            f"checkpoint {path} is corrupted or truncated ({e}); delete it to "
            "fall back to an older one, or use a fresh --workdir"
        ) from e
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {path} has format version {meta.get('format_version')},"
            f" this code reads version {FORMAT_VERSION}"
        )
    return arrays, meta
