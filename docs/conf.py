"""Sphinx configuration of the sb3_offppo documentation (built by ``make doc``; the test suite builds it with -W)."""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

from sb3_offppo.version import __version__

project = "sb3_offppo"
author = "sb3_offppo developers"
release = __version__
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.viewcode", "myst_parser"]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build"]
html_theme = "sphinx_rtd_theme"
# SB3's docstrings (":param x:") are reStructuredText field lists; napoleon leaves them as they are.
autodoc_member_order = "bysource"
autodoc_typehints = "description"
myst_heading_anchors = 3
suppress_warnings = ["myst.xref_missing"]
