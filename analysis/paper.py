"""The paper's published Table I, carried as package data (``analysis/data/paper_table1.csv``).

The CSV (columns metric, requirement, model, index_of_difficulty, value, note) is the paper's
Table I transcribed cell by cell: p_line, v_bell and u_triphasic have one value per
(requirement, model, ID); R_F one per (requirement, model) with ID 'all'.  An empty value is
an invalid cell (the paper's "-", v_bell of the position-only agents).  A note "two or three
muscle pairs triphasic" is the paper's asterisk on u_triphasic.

The file is read through ``importlib.resources`` relative to this package, so it works from
an installed wheel and never reads outside the package.
"""

from __future__ import annotations

import csv
import functools
import io
from importlib import resources
from typing import Dict, Optional, Tuple, Union

__all__ = [
    "MODELS",
    "REQUIREMENTS",
    "IDS",
    "METRICS",
    "PER_ID_METRICS",
    "paper_table",
    "paper_value",
    "paper_note",
    "normalise_requirement",
]

MODELS = ("baseline", "execution_noise", "optimality_principles", "hybrid")
REQUIREMENTS = ("pos", "pos_vel", "pos_vel_acc")
IDS = (2, 3, 4, 5)
METRICS = ("p_line", "v_bell", "u_triphasic", "R_F")
PER_ID_METRICS = ("p_line", "v_bell", "u_triphasic")
"""Metrics with one value per ID; R_F has one value per model and requirement."""

Key = Tuple[str, str, str, Union[int, str]]


def normalise_requirement(requirement: str) -> str:
    """'pos-vel-acc' -> 'pos_vel_acc' (the paper writes dashes, the code underscores)."""
    return str(requirement).strip().replace("-", "_")


@functools.lru_cache(maxsize=1)
def paper_table() -> Dict[Key, Tuple[Optional[float], str]]:
    """All cells: {(metric, requirement, model, ID or 'all'): (value or None, note)}."""
    text = (
        resources.files("analysis").joinpath("data", "paper_table1.csv").read_text(encoding="utf-8")
    )
    table: Dict[Key, Tuple[Optional[float], str]] = {}
    for row in csv.DictReader(io.StringIO(text)):
        raw_id = row["index_of_difficulty"].strip()
        index: Union[int, str] = "all" if raw_id == "all" else int(raw_id)
        raw = row["value"].strip()
        value = None if raw in ("", "-") else float(raw)
        key = (
            row["metric"].strip(),
            normalise_requirement(row["requirement"]),
            row["model"].strip(),
            index,
        )
        table[key] = (value, (row.get("note") or "").strip())
    return table


def _key(metric: str, requirement: str, model: str, index_of_difficulty) -> Key:
    requirement = normalise_requirement(requirement)
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {METRICS}, got {metric!r}")
    if requirement not in REQUIREMENTS:
        raise ValueError(f"requirement must be one of {REQUIREMENTS}, got {requirement!r}")
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    if metric == "R_F":
        return metric, requirement, model, "all"
    if index_of_difficulty is None or int(index_of_difficulty) not in IDS:
        raise ValueError(
            f"index_of_difficulty must be one of {IDS} for {metric}, got {index_of_difficulty!r}"
        )
    return metric, requirement, model, int(index_of_difficulty)


def paper_value(
    metric: str, requirement: str, model: str, index_of_difficulty: Optional[int] = None
) -> Optional[float]:
    """The paper's Table I value, or None for an invalid cell (the paper's "-").

    Args:
      metric: one of METRICS.  requirement: one of REQUIREMENTS (dashes accepted).
      model: one of MODELS.  index_of_difficulty: 2..5; ignored for R_F.

    Raises:
      ValueError: an unknown metric, requirement, model or ID.
    """
    return paper_table()[_key(metric, requirement, model, index_of_difficulty)][0]


def paper_note(
    metric: str, requirement: str, model: str, index_of_difficulty: Optional[int] = None
) -> str:
    """The transcription note of a cell ('' when none)."""
    return paper_table()[_key(metric, requirement, model, index_of_difficulty)][1]
