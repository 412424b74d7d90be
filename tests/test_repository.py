"""The checkout itself: what a new user's first steps leave in it stays out of ``git status`` (and of a ``git add -A``)."""

import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("path", [".venv/", "venv/", ".venv/lib/python3.11/site-packages/torch/__init__.py"])
def test_a_virtual_environment_in_the_checkout_is_ignored(path: str) -> None:
    """``python -m venv .venv`` (or ``venv``) in a fresh clone, the most common first step (issue 41, item 1)."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    # --no-index: the rules alone decide, whether or not such a folder exists (a trailing "/" names a folder).
    result = subprocess.run(["git", "check-ignore", "--no-index", "-q", path], cwd=REPO, capture_output=True)
    assert result.returncode == 0, f"{path} is not ignored by .gitignore"
