"""MkDocs hooks for the documentation site (``mkdocs.yml``: ``hooks``).

``docs/scenario.md`` is generated from the scenario's field descriptions, which write
tables as ``[z][x]`` (row z, column x). Markdown would read that as a reference link, so
the brackets are escaped when the site is built (outside code); the file itself stays as
generated.
"""

from __future__ import annotations

import re

_REFERENCE_LIKE = re.compile(r"\[(\w+)\]\[(\w+)\]")
_CODE_SPAN = re.compile(r"(`+).+?\1")  # `code` or ``code``, left as it is


def on_page_markdown(markdown: str, **_: object) -> str:
    """Escape ``[a][b]`` outside code spans and fenced code blocks."""
    lines = []
    fenced = False
    for line in markdown.splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
        elif not fenced:
            pieces, last = [], 0
            for span in _CODE_SPAN.finditer(line):
                pieces += [_escaped(line[last:span.start()]), span.group(0)]
                last = span.end()
            line = "".join([*pieces, _escaped(line[last:])])
        lines.append(line)
    return "\n".join(lines) + ("\n" if markdown.endswith("\n") else "")


def _escaped(text: str) -> str:
    return _REFERENCE_LIKE.sub(r"\\[\1\\]\\[\2\\]", text)
