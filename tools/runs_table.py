r"""The table of kept experiment runs (`experiments/runs.csv`): one row per training run that
a decision in the design record rests on, read from the run's own files.

  python tools/runs_table.py add WORKDIR --name hindsight_0/baseline_pos_id2 \
      --cpu_kind "AMD EPYC Zen 1 (family 23 model 1)" [--date 2026-12-22]

A row holds what the run tested (`name`), when and on which CPU kind (XLA's CPU numerics
differ between kinds: a seed names the same agent only on one kind), the cell and seed, its
settings as differences from today's `study` preset (so a row stays exact when the preset
moves), its budget and convergence, its CPU time, and the metrics of its final evaluation.
A row of the same name is replaced.  This script owns the table's format.
"""

import argparse
import csv
import datetime
import io
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

TABLE = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "experiments", "runs.csv"
)
COLUMNS = (
    "name",
    "date",
    "cpu_kind",
    "cell",
    "seed",
    "settings_vs_study",
    "forked_from_step",
    "steps",
    "total_steps",
    "finished",
    "converged_step",
    "cpu_min",
    "converged_cpu_min",
    "eval_policy_step",
    "eval_rollouts",
    "eval_action",
    "success_rate",
    "p_line",
    "v_bell",
    "u_triphasic",
    "u_triphasic_pairs",
    "u_triphasic_sequence",
    "movement_time",
    "movement_time_std",
)


def settings_vs_study(config):
    """'field=value; ...' where the run's resolved settings differ from today's `study`
    preset (time_limit counted only where it differs from the arm's 3 s)."""
    from agents.config import TrainConfig, flat_fields
    from agents.presets import get_preset

    study = flat_fields(get_preset("study").to_dict())
    ours = flat_fields(TrainConfig.from_dict(config).to_dict())  # fields added since: defaults
    diff = []
    for key in sorted(set(study) | set(ours)):
        a, b = study.get(key), ours.get(key)
        if key == "time_limit" and a is None and b == 3.0:
            continue
        if a != b:
            diff.append(f"{key}={b}")
    return "; ".join(diff)


def _num(value, digits=4):
    if value is None:
        return ""
    try:
        return f"{float(value):.{digits}g}"
    except (TypeError, ValueError):
        return str(value)


def describe(workdir, name, cpu_kind, date):
    """The table row of the run in `workdir`."""
    from agents import workdir as workdir_lib
    from agents.files import read_json

    config = workdir_lib.read_config(workdir)
    if not config:
        raise SystemExit(f"{workdir} holds no {workdir_lib.CONFIG_FILE}: not a training run")
    summary = workdir_lib.read_summary(workdir) or {}
    metrics = read_json(os.path.join(workdir, "evaluation", "metrics.json")) or {}
    rows = workdir_lib.read_log(workdir)
    last = rows[-1] if rows else {}
    evaluation = metrics.get("evaluation") or {}
    converged_cpu = summary.get("converged_cpu_s")
    converged_step = summary.get("converged_step")
    if not summary:  # still training (or stopped): the run's own criterion on its log
        from analysis.drift import converged_step as from_log

        converged_step = from_log(workdir)
        row = [r for r in rows if converged_step and int(float(r["step"])) == converged_step]
        converged_cpu = float(row[0]["cpu_s"]) if row and row[0].get("cpu_s") else None
    sequence = metrics.get("u_triphasic_sequence") or {}
    return dict(
        name=name,
        date=date,
        cpu_kind=cpu_kind,
        cell=config["env"],
        seed=config["seed"],
        settings_vs_study=settings_vs_study(config["config"]),
        forked_from_step=(config.get("forked_from") or {}).get("step", ""),
        steps=summary.get("steps", last.get("step", "")),
        total_steps=config["config"]["total_steps"],
        finished=bool(summary),
        converged_step="" if converged_step is None else converged_step,
        cpu_min=_num(float(summary.get("cpu_s", last.get("cpu_s") or "nan")) / 60, 3),
        converged_cpu_min="" if converged_cpu is None else _num(converged_cpu / 60, 3),
        eval_policy_step=metrics.get("policy_steps", ""),
        eval_rollouts=metrics.get("num_rollouts", ""),
        eval_action=(
            ""
            if not metrics
            else (evaluation.get("greedy_action") or "mean")
            if evaluation.get("deterministic", True)
            else "sampled"
        ),
        success_rate=_num(metrics.get("success_rate")),
        p_line=_num(metrics.get("p_line")),
        v_bell=_num(metrics.get("v_bell")),
        u_triphasic=_num(metrics.get("u_triphasic")),
        u_triphasic_pairs=_num(metrics.get("u_triphasic_pairs")),
        u_triphasic_sequence=" / ".join(f"{k} {v}" for k, v in sequence.items()),
        movement_time=_num(metrics.get("movement_time")),
        movement_time_std=_num(metrics.get("movement_time_std")),
    )


def read_table(path=TABLE):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def add(row, path=TABLE):
    from agents.files import write_text_atomic

    rows = [r for r in read_table(path) if r["name"] != row["name"]] + [row]
    os.makedirs(os.path.dirname(path), exist_ok=True)
    text = io.StringIO()
    writer = csv.DictWriter(text, COLUMNS)
    writer.writeheader()
    for r in sorted(rows, key=lambda r: (r["date"], r["name"])):
        writer.writerow({k: r.get(k, "") for k in COLUMNS})
    write_text_atomic(path, text.getvalue())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    a = sub.add_parser("add", help="add (or replace) the row of one run")
    a.add_argument("workdir")
    a.add_argument("--name", required=True, help="what the run tests, e.g. hindsight_0/<cell>")
    a.add_argument("--cpu_kind", required=True, help="the CPU the run trained on")
    a.add_argument("--date", default=datetime.date.today().isoformat())
    a.add_argument("--table", default=TABLE)
    args = parser.parse_args()
    row = describe(args.workdir, args.name, args.cpu_kind, args.date)
    add(row, args.table)
    print(", ".join(f"{k}={row[k]}" for k in COLUMNS))


if __name__ == "__main__":
    main()
