"""Sphinx configuration of the documentation site (``bash scripts/docs.sh`` builds it strictly)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# autodoc imports the checkout's packages (the editable install points at them too)
sys.path.insert(0, str(ROOT))

from cosim.config import __version__  # noqa: E402  (after the path is set)

project = "biglide-cosim"
author = "biglide-cosim contributors"
copyright = "the biglide-cosim contributors"
version = release = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "numpydoc",
]
source_suffix = {".md": "markdown"}
root_doc = "index"
# data files and pages kept beside the docs that are not pages of the site: the mutation
# results are data (docs/mutation.md reads them); figures are included by the pages
exclude_patterns = ["_build", "mutation-results.json", "mutation-survivors.toml"]

# the pages link to each other's sections by their headings (`page.md#a-heading`)
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

# numpydoc: the docstrings' sections; no autosummary tables of members (the API page lists them)
numpydoc_show_class_members = False
# numpydoc loads autosummary; the site has no autosummary tables (and no .rst sources to
# generate them into)
autosummary_generate = False
numpydoc_xref_param_type = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"

html_theme = "furo"
html_title = f"biglide-cosim {version}"
