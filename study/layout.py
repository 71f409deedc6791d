"""The study directory's own files, beside its jobs' workdirs (`study.jobs.job_dir`)."""

import os

from agents.files import read_json

SETTINGS_FILE = "study.json"
"""The study's settings (study.run.check_study_settings): the preset, overrides and rollouts
that every job of the directory shares, and one entry per run of the study."""


def read_settings(study_dir):
    """The study's settings (`SETTINGS_FILE`'s content), {} when there are none or they cannot
    be read."""
    return read_json(os.path.join(study_dir, SETTINGS_FILE)) or {}
