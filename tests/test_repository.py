"""The repository's own files speak of the project only: no machine's paths, no build diary.

Every tracked text file is checked (code, tests, documents, shipped results and kept
experiments), so a path into a build machine's scratch folder or a sentence dated by a
numbered work period or tracker issue cannot be committed unnoticed.
"""

import os
import re
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# An absolute path into a machine's scratch, home or temporary folders.
MACHINE_PATH = re.compile(r"(?<![\w.])/(?:work|tmp|root|home|Users|mnt|scratch|var/folders)/")
# Build history told by numbered work periods or by the numbers of a tracker that is not in
# the repository ("session 7", "issue 12 item 4").
HISTORY = re.compile(r"\b(?:session|issue)s? ?#?\d+", re.IGNORECASE)
TEXT = (".py", ".json", ".csv", ".md", ".txt", ".toml", ".cfg", ".sh", ".yml", ".yaml", ".ini")
THIS_FILE = os.path.relpath(os.path.abspath(__file__), ROOT)


def tracked_text_files():
    """Paths (relative to the repository root) of the tracked text files; the tree's files
    when this is not a git checkout."""
    try:
        out = subprocess.run(
            ["git", "-C", ROOT, "ls-files", "-z"], capture_output=True, text=True, check=True
        ).stdout.split("\0")
    except (OSError, subprocess.CalledProcessError):
        out = [
            os.path.relpath(os.path.join(d, f), ROOT)
            for d, dirs, names in os.walk(ROOT)
            if not dirs.__setitem__(slice(None), [x for x in dirs if not x.startswith(".")])
            for f in names
        ]
    keep = [p for p in out if p and (p.endswith(TEXT) or p.startswith(".ci/"))]
    return [p for p in keep if p != THIS_FILE and os.path.isfile(os.path.join(ROOT, p))]


def _offending(pattern):
    found = []
    for rel in tracked_text_files():
        with open(os.path.join(ROOT, rel), encoding="utf-8", errors="replace") as f:
            for number, line in enumerate(f, 1):
                if pattern.search(line):
                    found.append(f"{rel}:{number}: {line.strip()[:120]}")
    return found


def test_no_file_holds_a_machine_path():
    offending = _offending(MACHINE_PATH)
    assert not offending, "machine paths in committed files:\n" + "\n".join(offending)


def test_no_file_dates_itself_by_work_period_or_tracker_issue():
    offending = _offending(HISTORY)
    assert not offending, "build-history references in committed files:\n" + "\n".join(offending)


def test_the_patterns_find_what_they_mean_only():
    assert MACHINE_PATH.search('"workdir": "/work/exp/run"')
    assert MACHINE_PATH.search("see /tmp/x")
    assert not MACHINE_PATH.search('"workdir": "run", "files": {"metrics": "evaluation/m.json"}')
    assert not MACHINE_PATH.search("results/hybrid/seed_0/work/")
    assert HISTORY.search("(BUILD_NOTES.md, session 7)")
    assert HISTORY.search("Kill-safety (issue 12): the lock")
    assert HISTORY.search("see #26 and Issue #3")
    assert not HISTORY.search("one session of training; a dm_env step issues an action")
    assert not HISTORY.search("seed 12, 0.8 of each batch")


def test_the_check_sees_the_whole_tree():
    files = tracked_text_files()
    for expected in ("README.md", "agents/train.py", "arm_suite/reach.py", ".ci/run"):
        assert expected in files
    assert THIS_FILE not in files
