"""Regenerate the golden files in this folder, then check them.

    .venv/bin/python tests/golden/regenerate.py

1. removes every golden file here (all but README.md and this script), so that a file the
   commands no longer write does not linger;
2. runs tests/test_cli.py with HERITAGE_SURVEY_REGEN_GOLDEN=1: each golden comparison
   writes its file instead of comparing (pytest's warnings summary names each one);
3. runs tests/test_cli.py again normally: the new files must now pass.

Then review the change with ``git diff tests/golden`` before committing it: a golden diff
is a change of what users see.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
KEEP = {HERE / "README.md", HERE / "regenerate.py"}
TESTS = ["tests/test_cli.py"]


def main() -> int:
    for p in sorted(HERE.rglob("*"), reverse=True):  # files first, then emptied folders
        if p in KEEP or "__pycache__" in p.parts:
            continue
        if p.is_file():
            p.unlink()
        elif p.is_dir() and not any(p.iterdir()):
            p.rmdir()
    pytest = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *TESTS]
    env = {**os.environ, "HERITAGE_SURVEY_REGEN_GOLDEN": "1"}
    rc = subprocess.call(pytest, cwd=REPO, env=env)
    if rc != 0:
        print(f"regeneration run failed (exit {rc})", file=sys.stderr)
        return rc
    env.pop("HERITAGE_SURVEY_REGEN_GOLDEN")
    rc = subprocess.call(pytest, cwd=REPO, env=env)
    if rc == 0:
        print("golden files regenerated and checked; review them with: git diff --stat tests/golden")
    return rc


if __name__ == "__main__":
    sys.exit(main())
