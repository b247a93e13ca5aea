"""Sphinx configuration: Markdown pages (myst-parser) and the core's API from its docstrings.

``make docs`` builds it into ``doc/_build/html``; ``make test`` builds it with warnings as errors,
so a broken cross-reference or a docstring Sphinx cannot read fails CI. rosdoc2 finds this
directory (``doc/``, the layout docs.ros.org builds) and its ``conf.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the package, for autodoc, without an install

project = "stepclimb_ros"
author = "stepclimb_ros developers"
release = "0.1.0"
extensions = ["myst_parser", "sphinx.ext.autodoc"]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]
myst_heading_anchors = 3  # "page.md#a-heading" links, as GitHub renders them
myst_enable_extensions = ["colon_fence"]
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_typehints_format = "short"
autodoc_default_options = {"members": True, "show-inheritance": True}
html_theme = "alabaster"
html_title = "stepclimb_ros"
