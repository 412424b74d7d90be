"""The documentation site builds with no warning (a broken reference or docstring fails the suite)."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_docs_build_without_warnings(tmp_path: Path) -> None:
    pytest.importorskip("sphinx", reason="the docs extra is not installed (make test installs it)")
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html", "-q", str(REPO / "docs"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    page = (tmp_path / "offppo.html").read_text(encoding="utf-8")
    # autodoc rendered the class's parameters from its docstring
    assert "lr_adaptation" in page and "buffer_size" in page
