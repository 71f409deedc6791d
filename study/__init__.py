"""The study runner: which (cell, seed) jobs to run, their state on disk, scheduling, retries
and the backends that run them (local processes or Ray).

- `study.run`: cell and seed selection, the study directory's settings, the driver
  (`run_study`) and the CLI (`python -m study`, `arm-study`).
- `study.jobs`: one job (train, then evaluate, in a fresh process) and its files.
- `study.status`: where each job stands (progress lines, `--status`).
- `study.backends`: local spawn processes or Ray tasks.

The report and the paper's claims are analysis's (`analysis.report`, `analysis.claims`).
"""
