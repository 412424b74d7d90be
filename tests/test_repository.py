"""The checkout itself: what a new user's first steps leave in it stays out of ``git status`` (and of a ``git add -A``)."""

import re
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


def _ignored(path: str) -> bool:
    return subprocess.run(["git", "check-ignore", "--no-index", "-q", path], cwd=REPO, capture_output=True).returncode == 0


def test_new_final_models_stay_out_of_git_except_where_a_documented_command_loads_them() -> None:
    """Final models are two thirds of what a run adds to ``.git`` (issue 41, item 5). A new run's stays out, except
    in the grids that a ``python -m benchmarks.recheck benchmarks/results/<grid>`` of the docs or notes loads; the
    models committed before stay tracked."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    docs = [REPO / "README.md", REPO / "benchmarks" / "README.md", *REPO.glob("docs/*.md")]
    docs += REPO.glob("benchmarks/results/*/notes.md")
    text = "\n".join(path.read_text(encoding="utf-8") for path in docs)
    loaded = set(re.findall(r"python -m benchmarks\.recheck benchmarks/results/([\w-]+)", text))
    assert {"main", "narrowing", "narrowing_cause"} <= loaded
    for grid in loaded:
        assert not _ignored(f"benchmarks/results/{grid}/Hopper-v4/new_variant/seed_9/final_model.zip"), grid
    for grid in ("zoo_screen", "reuse_confirm", "a_new_grid"):
        assert _ignored(f"benchmarks/results/{grid}/Hopper-v4/new_variant/seed_9/final_model.zip"), grid
    # What the report and the runner read stays in git, and tracked models stay tracked.
    for name in ("updates.csv.gz", "episodes.csv", "evals.csv", "done.json", "final_vecnormalize.pkl"):
        assert not _ignored(f"benchmarks/results/a_new_grid/Hopper-v4/v/seed_0/{name}"), name
    tracked = subprocess.run(
        ["git", "ls-files", "benchmarks/results/reuse_confirm"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.split()
    assert any(path.endswith("/final_model.zip") for path in tracked)


def test_every_grid_file_has_a_row_in_the_benchmarks_guide() -> None:
    """A user looks a grid up in ``benchmarks/README.md``'s table (what it asked, how to run it); a grid added
    without a row there is one they cannot find."""
    guide = (REPO / "benchmarks" / "README.md").read_text()
    rows = {
        name
        for line in guide.splitlines()
        if line.startswith("| `")
        for name in re.findall(r"`([\w.]+\.yml)`", line.split("|")[1])
    }
    missing = sorted(path.name for path in (REPO / "benchmarks" / "grids").glob("*.yml") if path.name not in rows)
    assert not missing, f"grids without a row in benchmarks/README.md: {missing}"


def test_the_readme_stays_a_few_minutes_of_reading() -> None:
    """Issue 40's limit: the README stays under 10,000 characters (lab notes belong in the grids' notes.md)."""
    characters = len((REPO / "README.md").read_text(encoding="utf-8"))
    assert characters < 10_000, f"README.md has {characters} characters"
