"""Sphinx configuration of the multiuav documentation (Furo theme, Markdown pages via MyST).

Build: ``make docs`` (``python -m sphinx -W --keep-going -b html docs docs/_build/html``);
warnings are errors. The pages are Markdown (``*.md``); the API reference is autodoc of the
package in this checkout.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # autodoc imports multiuav (and train/) from this checkout

import multiuav  # noqa: E402

project = "multiuav"
author = "multiuav developers"
copyright = "multiuav developers"
version = release = multiuav.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
templates_path: list[str] = []

# MyST: ::: fences, definition lists, $math$; links to headings (``page.md#a-heading``) down
# to level 3 get anchors.
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3

# autodoc: members in source order; the docstrings are the reference (numpy / Google sections
# through napoleon).
# Each automodule of api-reference.md names its members (``:members:``), so a re-exported name is
# documented once, where it is defined.
autodoc_member_order = "bysource"
autodoc_typehints = "description"
# Only this package's own docstrings: a method without one (e.g. SingleUAVEnv.step) would
# otherwise show the Gymnasium / PettingZoo base-class docstring, whose markup is not ours.
autodoc_inherit_docstrings = False
napoleon_google_docstring = True
napoleon_numpy_docstring = False

html_theme = "furo"
html_title = f"multiuav {release}"
html_static_path = ["_static"]
