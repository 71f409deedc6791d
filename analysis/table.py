"""Our results beside the paper's Table I, in the paper's layout (Markdown and CSV).

Layout: rows are metric x requirement (p_line, v_bell, u_triphasic, R_F, each for pos,
pos_vel, pos_vel_acc); columns are model x ID (baseline ID 2..5, execution_noise ID 2..5,
optimality_principles ..., hybrid ...).  R_F has one value per model and requirement: it is
written in the model's first ID column (ID 2) and the model's other three R_F columns stay
empty.

Cell text: ``"ours (paper)"`` in every cell that was run, e.g. ``"0.95 (0.97)"``; with a spread
``"0.95±0.02 (0.97)"`` (``<metric>_std``, e.g. the standard deviation over seeds).  An
invalid value (NaN, e.g. a v_bell profile that never falls under 10 % of its peak) is
written "-", on our side and on the paper's.  A cell that was not run is blank.  A u_triphasic
value carries "*" when two or three muscle pairs were triphasic (our
``u_triphasic_pairs >= 2``; the paper's asterisk).  No cell ever holds a bare "nan".

Input: a list of per-cell result dicts::

    {'model': 'hybrid', 'requirement': 'pos_vel_acc', 'index_of_difficulty': 5,
     'p_line': 0.98, 'v_bell': 0.97, 'u_triphasic': 1, 'movement_time': 0.61,
     # optional:
     'p_line_std': 0.01, 'v_bell_std': ..., 'u_triphasic_std': ..., 'movement_time_std': ...,
     'u_triphasic_pairs': 2, 'n_seeds': 3}

Convergence (optional keys ``n_converged`` and ``n_seeds``): ``n_converged`` is the number of
the cell's seeds whose agent counts (training converged and the agent reaches the evaluation
target; the caller aggregates the metrics over those seeds only).  A cell with
``n_converged == 0`` shows ``n/c`` in place of every value -- the path, profile and muscle
pattern of an agent that does not reach are not those of a reach, so no bare value stands for
it -- and is left out of R_F; a cell with ``0 < n_converged < n_seeds`` carries ``[k/n]``.

Layouts: ``build_table`` is the paper's full layout (lines of ~500 characters: for files and
spreadsheets); ``to_compact_markdown`` is one table per model (rows requirement x metric,
columns ID 2..5, R_F in the ID2 column of its row), cells without the spread, each line under
``COMPACT_WIDTH`` characters: for a terminal.

A metric key that is absent or None counts as missing (blank cell); NaN counts as invalid
("-").  R_F is computed here: ``metrics.fitts_correlation`` of the cells' movement times
(s) against their IDs, over the IDs of that model and requirement that have a finite
movement time; it needs at least 3 such IDs, otherwise the cell is blank and a note says why.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import pathlib
import warnings
from typing import Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

from analysis import metrics, paper
from analysis.paper import IDS, METRICS, MODELS, PER_ID_METRICS, REQUIREMENTS

__all__ = [
    "ResultsTable",
    "format_cells",
    "r_f_values",
    "build_table",
    "to_markdown",
    "to_csv",
    "long_rows",
    "write_table",
    "compact_tables",
    "to_compact_markdown",
    "MIN_IDS_FOR_RF",
    "NOT_CONVERGED",
    "COMPACT_WIDTH",
]

NOT_CONVERGED = "n/c"
"""Cell text for a cell none of whose seeds converged (see the module docstring)."""
COMPACT_WIDTH = 120
"""Lines of ``to_compact_markdown`` are shorter than this (characters)."""

MIN_IDS_FOR_RF = 3
"""Fewest IDs with a finite movement time for R_F to be computed."""

_DECIMALS = {"p_line": 2, "v_bell": 2, "u_triphasic": 0, "R_F": 3}
Key = Tuple[str, str, str, Union[int, str]]


@dataclasses.dataclass(frozen=True)
class ResultsTable:
    """The table in the paper's layout: ``header`` and ``rows`` of strings, ``notes``."""

    header: Tuple[str, ...]
    rows: Tuple[Tuple[str, ...], ...]
    notes: Tuple[str, ...]


def _is_missing(value) -> bool:
    return value is None


def _is_invalid(value) -> bool:
    try:
        return not math.isfinite(float(value))
    except (TypeError, ValueError):
        return True


def _fmt(metric: str, value: float) -> str:
    decimals = _DECIMALS[metric]
    if metric == "u_triphasic":
        v = float(value)
        return str(int(round(v))) if abs(v - round(v)) < 1e-9 else f"{v:.2f}"
    return f"{float(value):.{decimals}f}"


def _ours_text(metric: str, value, std=None, star: bool = False) -> Optional[str]:
    """Our side of a cell: None when missing, '-' when invalid."""
    if _is_missing(value):
        return None
    if _is_invalid(value):
        return "-"
    text = _fmt(metric, value)
    if std is not None and not _is_invalid(std):
        text += "±" + (f"{float(std):.2f}" if metric == "u_triphasic" else _fmt(metric, std))
    return text + ("*" if star else "")


def _paper_text(metric: str, requirement: str, model: str, index) -> str:
    value = paper.paper_value(metric, requirement, model, index)
    if value is None:
        return "-"
    note = paper.paper_note(metric, requirement, model, index)
    return _fmt(metric, value) + ("*" if "two or three" in note else "")


def _index_results(results: Iterable[Mapping]) -> Dict[Tuple[str, str, int], Mapping]:
    cells: Dict[Tuple[str, str, int], Mapping] = {}
    for i, r in enumerate(results):
        try:
            model = r["model"]
            requirement = paper.normalise_requirement(r["requirement"])
            index = int(r["index_of_difficulty"])
        except KeyError as err:
            raise ValueError(
                f"result {i} lacks the key {err}; each result needs 'model', "
                "'requirement' and 'index_of_difficulty'"
            ) from None
        if model not in MODELS:
            raise ValueError(f"result {i}: model must be one of {MODELS}, got {model!r}")
        if requirement not in REQUIREMENTS:
            raise ValueError(
                f"result {i}: requirement must be one of {REQUIREMENTS}, got {r['requirement']!r}"
            )
        if index not in IDS:
            raise ValueError(
                f"result {i}: index_of_difficulty must be one of {IDS}, got "
                f"{r['index_of_difficulty']!r}"
            )
        key = (model, requirement, index)
        if key in cells:
            raise ValueError(
                f"two results for the cell {key}; pass one dict per cell "
                "(aggregate seeds first, with '<metric>_std' and 'n_seeds')"
            )
        cells[key] = r
    return cells


def _n_converged(r: Mapping) -> Optional[int]:
    value = r.get("n_converged")
    return None if value is None or _is_invalid(value) else int(value)


def _marker(r: Mapping) -> str:
    """' [k/n]' when only some seeds converged, else ''."""
    k, n = _n_converged(r), r.get("n_seeds")
    if k is None or n is None or _is_invalid(n) or k >= int(n) or k == 0:
        return ""
    return f" [{k}/{int(n)}]"


def _r_f(cells: Mapping[Tuple[str, str, int], Mapping], model: str, requirement: str):
    """(r or None, note or None) for one model and requirement."""
    run = {k[2]: r for k, r in cells.items() if k[0] == model and k[1] == requirement}
    if not run:
        return None, None
    left_out = sorted(i for i, r in run.items() if _n_converged(r) == 0)
    run = {i: r for i, r in run.items() if i not in left_out}
    ids, mts = [], []
    for index in sorted(run):
        mt = run[index].get("movement_time")
        if mt is not None and not _is_invalid(mt):
            ids.append(index)
            mts.append(float(mt))
    if len(ids) < MIN_IDS_FOR_RF:
        return None, (
            f"R_F for {model}, {requirement} not computed: movement times for "
            f"{len(ids)} ID(s) {ids}, need at least {MIN_IDS_FOR_RF}"
            + (f" (not converged: IDs {left_out})." if left_out else ".")
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", metrics.MetricWarning)
        r = metrics.fitts_correlation(ids, mts, min_points=MIN_IDS_FOR_RF)
    note = None
    if len(ids) < len(IDS):
        note = f"R_F for {model}, {requirement} over IDs {ids} only" + (
            f" (not converged: IDs {left_out})." if left_out else "."
        )
    if _is_invalid(r):
        note = (
            f"R_F for {model}, {requirement} undefined (constant movement time over IDs "
            f"{ids}); shown as '-'."
        )
    return r, note


def r_f_values(results: Sequence[Mapping]) -> Dict[Tuple[str, str], float]:
    """R_F per (model, requirement) of per-cell results, as Table I shows it (the claims
    judge these same values): only groups with at least ``MIN_IDS_FOR_RF`` IDs of finite
    movement time among the cells that count; NaN where the movement time is constant."""
    cells = _index_results(results)
    out = {}
    for model, requirement in sorted({key[:2] for key in cells}):
        r, _ = _r_f(cells, model, requirement)
        if r is not None:
            out[(model, requirement)] = r
    return out


def format_cells(
    results: Sequence[Mapping], spread: bool = True
) -> Tuple[Dict[Key, str], List[str]]:
    """The text of every cell that was run, and the notes (``spread=False``: without '±').

    Returns:
      ({(metric, requirement, model, ID or 'all'): 'ours (paper)'}, notes).  Cells not run
      are absent; a run cell whose metric is missing (absent or None) is absent too.

    Raises:
      ValueError: a result lacks its identifying keys, names an unknown model /
        requirement / ID, or two results name the same cell.
    """
    cells = _index_results(results)
    out: Dict[Key, str] = {}
    notes: List[str] = []
    for (model, requirement, index), r in cells.items():
        for metric in PER_ID_METRICS:
            star = (
                metric == "u_triphasic"
                and r.get("u_triphasic_pairs") is not None
                and not _is_invalid(r["u_triphasic_pairs"])
                and float(r["u_triphasic_pairs"]) >= 2
            )
            if _n_converged(r) == 0:
                ours = NOT_CONVERGED
            else:
                std = r.get(f"{metric}_std") if spread else None
                ours = _ours_text(metric, r.get(metric), std, star)
                if ours is None:
                    continue
                ours += _marker(r)
            out[(metric, requirement, model, index)] = (
                f"{ours} ({_paper_text(metric, requirement, model, index)})"
            )
    for requirement in REQUIREMENTS:
        for model in MODELS:
            r_f, note = _r_f(cells, model, requirement)
            if note:
                notes.append(note)
            if r_f is not None:
                ours = _ours_text("R_F", r_f)
                out[("R_F", requirement, model, "all")] = (
                    f"{ours} ({_paper_text('R_F', requirement, model, None)})"
                )
    return out, notes


def _column_names() -> List[str]:
    return [f"{model} ID{index}" for model in MODELS for index in IDS]


def build_table(results: Sequence[Mapping]) -> ResultsTable:
    """The full table (12 rows x 16 model-ID columns) in the paper's layout."""
    cells, notes = format_cells(results)
    rows = []
    for metric in METRICS:
        for requirement in REQUIREMENTS:
            row = [metric, requirement]
            for model in MODELS:
                for j, index in enumerate(IDS):
                    if metric == "R_F":
                        text = cells.get((metric, requirement, model, "all"), "") if j == 0 else ""
                    else:
                        text = cells.get((metric, requirement, model, index), "")
                    row.append(text)
            rows.append(tuple(row))
    seeds = sorted(
        {
            int(r["n_seeds"])
            for r in results
            if r.get("n_seeds") is not None and not _is_invalid(r["n_seeds"])
        }
    )
    legend = [
        "Cells: ours (paper). ± is the spread given with our value (e.g. std over seeds).",
        "'-': invalid (v_bell: the speed never falls under 10 % of its peak). Blank: not run.",
        "u_triphasic: 1 if at least one muscle pair (S, B, E) is triphasic; "
        "* = two or three pairs.",
        "R_F: Pearson r of movement time vs ID over the IDs run (one value per model and "
        "requirement, under the model's ID2 column).",
    ]
    if any(_n_converged(r) is not None for r in results):
        legend.append(
            f"{NOT_CONVERGED}: no seed of the cell converged to an agent that reaches the "
            "target (no value shown, left out of R_F); [k/n]: values over the k of n seeds "
            "that did."
        )
    if seeds:
        legend.append("Seeds per cell: " + ", ".join(map(str, seeds)) + ".")
    return ResultsTable(
        ("metric", "requirement", *_column_names()), tuple(rows), tuple(legend + notes)
    )


def compact_tables(results: Sequence[Mapping]) -> List[Tuple[str, ResultsTable]]:
    """The terminal layout: [(model, table)] for each model with a run cell; each table has
    rows (requirement, metric) for the requirements run, columns ID2..ID5, R_F in its row's
    ID2 column, cells 'ours[*][ [k/n]] (paper)' without the spread."""
    cells, notes = format_cells(results, spread=False)
    run = _index_results(results)
    out = []
    for model in MODELS:
        requirements = [q for q in REQUIREMENTS if any(k[:2] == (model, q) for k in run)]
        if not requirements:
            continue
        rows = []
        for requirement in requirements:
            for metric in METRICS:
                if metric == "R_F":
                    text = cells.get((metric, requirement, model, "all"), "")
                    row = [text] + [""] * (len(IDS) - 1)
                else:
                    row = [cells.get((metric, requirement, model, i), "") for i in IDS]
                rows.append((requirement, metric, *row))
        header = ("requirement", "metric", *(f"ID{i}" for i in IDS))
        model_notes = tuple(n for n in notes if f" {model}, " in n)
        out.append((model, ResultsTable(header, tuple(rows), model_notes)))
    return out


def _aligned(header: Sequence[str], rows: Sequence[Sequence[str]]) -> List[str]:
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows)]

    def line(cells):
        return "| " + " | ".join(str(c).ljust(w) for c, w in zip(cells, widths)) + " |"

    return [line(header), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [
        line(r) for r in rows
    ]


def to_compact_markdown(results: Sequence[Mapping]) -> str:
    """``compact_tables`` as aligned Markdown, one '### <model>' section each, notes after."""
    lines = []
    for model, t in compact_tables(results):
        lines += [f"### {model}", ""] + _aligned(t.header, t.rows) + [""]
        lines += [f"- {n}" for n in t.notes] + ([""] if t.notes else [])
    return "\n".join(lines) + "\n"


def to_markdown(table: ResultsTable) -> str:
    """Markdown pipe table followed by its notes as a bullet list."""

    def line(cells):
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    lines = [line(table.header), "|" + "|".join(["---"] * len(table.header)) + "|"]
    lines += [line(row) for row in table.rows]
    lines.append("")
    lines += [f"- {note}" for note in table.notes]
    return "\n".join(lines) + "\n"


def to_csv(table: ResultsTable, path) -> pathlib.Path:
    """Write the table (header and rows, no notes) as CSV (UTF-8); returns the path."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(table.header)
        writer.writerows(table.rows)
    return path


def long_rows(results: Sequence[Mapping]) -> List[Dict[str, str]]:
    """One row per run cell and metric (machine-readable): metric, requirement, model,
    index_of_difficulty ('all' for R_F), ours, ours_std, paper, cell ('' when missing)."""
    cells_text, _ = format_cells(results)
    cells = _index_results(results)
    rows = []

    def num(v):
        return "" if v is None else ("-" if _is_invalid(v) else repr(float(v)))

    for (model, requirement, index), r in sorted(cells.items()):
        for metric in PER_ID_METRICS:
            p = paper.paper_value(metric, requirement, model, index)
            rows.append(
                {
                    "metric": metric,
                    "requirement": requirement,
                    "model": model,
                    "index_of_difficulty": str(index),
                    "ours": num(r.get(metric)),
                    "ours_std": num(r.get(f"{metric}_std")),
                    "paper": "-" if p is None else repr(p),
                    "cell": cells_text.get((metric, requirement, model, index), ""),
                }
            )
    for requirement in REQUIREMENTS:
        for model in MODELS:
            r_f, _ = _r_f(cells, model, requirement)
            if r_f is None:
                continue
            p = paper.paper_value("R_F", requirement, model)
            rows.append(
                {
                    "metric": "R_F",
                    "requirement": requirement,
                    "model": model,
                    "index_of_difficulty": "all",
                    "ours": num(r_f),
                    "ours_std": "",
                    "paper": repr(p),
                    "cell": cells_text.get(("R_F", requirement, model, "all"), ""),
                }
            )
    return rows


def write_table(
    results: Sequence[Mapping], markdown_path, csv_path, long_csv_path=None
) -> Tuple[pathlib.Path, ...]:
    """Write the table as Markdown (with notes) and CSV (paper layout); optionally also the
    long form of ``long_rows``.  Returns the written paths."""
    table = build_table(results)
    md = pathlib.Path(markdown_path)
    md.parent.mkdir(parents=True, exist_ok=True)
    md.write_text(to_markdown(table), encoding="utf-8")
    written = [md, to_csv(table, csv_path)]
    if long_csv_path is not None:
        path = pathlib.Path(long_csv_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = long_rows(results)
        fields = [
            "metric",
            "requirement",
            "model",
            "index_of_difficulty",
            "ours",
            "ours_std",
            "paper",
            "cell",
        ]
        with path.open("w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)
        written.append(path)
    return tuple(written)
