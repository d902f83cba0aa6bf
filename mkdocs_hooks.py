"""mkdocs hook: render the Sphinx cross-reference roles of pasmap's docstrings as plain code.

The docstrings use numpydoc with Sphinx roles (``:class:`~pasmap.lidar.CellState```); mkdocstrings
renders the role's name as text before the code. This drops the role and, as Sphinx does, shortens
a ``~``-prefixed target to its last component.
"""

from __future__ import annotations

import re

_ROLE = re.compile(r":(?:class|meth|func|mod|data|attr|obj|exc):<code>(~?)([^<]*)</code>")


def _code(match: re.Match[str]) -> str:
    target = match.group(2)
    if match.group(1):
        target = target.rsplit(".", 1)[-1]
    return f"<code>{target}</code>"


def on_page_content(html: str, **kwargs: object) -> str:
    return _ROLE.sub(_code, html)
