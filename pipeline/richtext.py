"""Data in rich output: everything that comes from inputs or the lake is printed as literal text.

rich parses ``[...]`` in strings as markup, so a song name or a quarantine reason holding ``[/]``
would crash a table and ``[link=...]`` would render a link. Every value that is not our own markup
goes through :func:`esc` before it reaches a table cell, a title or a message.
"""

from __future__ import annotations

from rich.markup import escape


def esc(value: object) -> str:
    """``value`` as text that rich prints verbatim (markup characters escaped)."""
    return escape(str(value))
