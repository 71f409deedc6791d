"""The repository's own files: what the study ships must not hold a machine's paths."""

import os
import re
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# An absolute path into a machine's scratch, home or temporary folders.
MACHINE_PATH = re.compile(r"(?<![\w.])/(?:work|tmp|root|home|Users|mnt|scratch|var/folders)/")
SHIPPED = ("results", "experiments")  # the folders of shipped agents and kept experiments


def _tracked(folder):
    try:
        out = subprocess.run(
            ["git", "-C", ROOT, "ls-files", "--", folder],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: the tree itself
        out = [
            os.path.relpath(os.path.join(d, f), ROOT)
            for d, _, names in os.walk(os.path.join(ROOT, folder))
            for f in names
        ]
    return [p for p in out if p.endswith((".json", ".csv", ".md", ".txt"))]


def test_shipped_results_and_experiments_hold_no_machine_paths():
    offending = []
    for folder in SHIPPED:
        for rel in _tracked(folder):
            with open(os.path.join(ROOT, rel), encoding="utf-8", errors="replace") as f:
                for number, line in enumerate(f, 1):
                    if MACHINE_PATH.search(line):
                        offending.append(f"{rel}:{number}: {line.strip()[:120]}")
    assert not offending, "machine paths in shipped files:\n" + "\n".join(offending)


def test_the_path_pattern_finds_machine_paths_only():
    assert MACHINE_PATH.search('"workdir": "/work/exp/run"')
    assert MACHINE_PATH.search("see /tmp/x")
    assert not MACHINE_PATH.search('"workdir": "run", "files": {"metrics": "evaluation/m.json"}')
    assert not MACHINE_PATH.search("results/hybrid/seed_0/work/")
