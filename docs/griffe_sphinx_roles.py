"""griffe extension: contopt's docstrings use Sphinx's roles (numpydoc style); render them
in Markdown for mkdocstrings.

``:math:`x``` becomes ``\\(x\\)`` (arithmatex), a ``.. math::`` block a ``$$`` block,
``:class:`~a.b.C``` and the other cross-reference roles become ``C`` in code (the
full path without ``~``), and ````literal```` becomes ``literal`` in code.
"""

from __future__ import annotations

import re
import textwrap
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(class|func|meth|mod|data|attr|exc|obj):`~?([^`]+)`")
_MATH = re.compile(r":math:`([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")
_BLOCK = re.compile(
    r"^(?P<indent>[ \t]*)\.\. math::[ \t]*\n((?:(?P=indent)[ \t]+.*\n|[ \t]*\n)+)", re.M
)


def _role(match: re.Match[str]) -> str:
    target = match.group(2)
    return f"`{target.rsplit('.', 1)[-1]}`" if match.group(0).count("~") else f"`{target}`"


def _block(match: re.Match[str]) -> str:
    body = textwrap.dedent(match.group(2)).strip("\n")
    indent = match.group("indent")
    return f"{indent}$$\n{textwrap.indent(body, indent)}\n{indent}$$\n\n"


def markdown(text: str) -> str:
    """A docstring's Sphinx markup in Markdown."""
    text = _BLOCK.sub(_block, text)
    text = _MATH.sub(lambda m: f"\\({m.group(1)}\\)", text)
    text = _ROLE.sub(_role, text)
    return _LITERAL.sub(lambda m: f"`{m.group(1)}`", text)


class SphinxRoles(griffe.Extension):
    """Rewrite every docstring once it is loaded."""

    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown(obj.docstring.value)
