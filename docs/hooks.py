"""mkdocs hook: drop the figure marks of `docs/render_pages.py` before a page is rendered.

A page writes a generated figure as `<!--n:key-->value<!--/n-->`. In Markdown a line that
starts with `<!--` opens a raw HTML block, so a mark at the start of a line would break its
paragraph (or leave the paragraph unrendered). The site shows only the values.
"""

from __future__ import annotations

import re

_MARK = re.compile(r"<!--n:[a-z0-9_.]+-->(.*?)<!--/n-->", re.S)


def strip_marks(markdown: str) -> str:
    """`markdown` with every `<!--n:key-->value<!--/n-->` replaced by `value`."""
    return _MARK.sub(lambda m: m.group(1), markdown)


def on_page_markdown(markdown: str, **kwargs) -> str:
    return strip_marks(markdown)
