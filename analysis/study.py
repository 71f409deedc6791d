"""Alias of the study runner, which lives in the `study` package (study.run):
`python -m analysis.study ...` is `python -m study ...`, kept for existing scripts."""

from study.run import job_dir, main, parse_seeds, run_study, select_cells  # noqa: F401

if __name__ == "__main__":
    main()
