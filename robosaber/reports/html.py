"""Small HTML building blocks for the reports: page shell, embedded PNGs, tables, banner.

Pages are single files: figures are embedded as base64 ``data:`` URIs (the PNG files are also kept
next to the page for reuse), every text value is HTML-escaped, and no script or external resource
is loaded.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

SYNTHETIC_BANNER = (
    '<div class="synthetic-banner" role="alert">Synthetic data: the numbers in this report come from '
    "synthetic data, not from real players.</div>"
)

_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 60em; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 1.8em; }
table { border-collapse: collapse; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1em 0; } figcaption { font-size: 0.9em; color: #555; }
img.figure { max-width: 100%; }
tr.failed td { background: #fde2e2; } td.flag { color: #b00020; font-weight: bold; }
.synthetic-banner { background: #fff3cd; border: 2px solid #e0a800; padding: 0.7em 1em;
  font-weight: bold; margin-bottom: 1em; }
"""


def esc(value: Any) -> str:
    """HTML-escaped text of ``value``."""
    return html.escape(str(value), quote=True)


def fmt(value: Any, digits: int = 3) -> str:
    """Numbers with ``digits`` significant decimals, NaN as an en dash, anything else as text."""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "\u2013" if math.isnan(value) else f"{value:.{digits}f}"
    return str(value)


def png_figure(path: str | Path, caption: str, alt: str) -> str:
    """A ``<figure>`` embedding the PNG at ``path`` as a data URI."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (
        f'<figure><img class="figure" alt="{esc(alt)}" data-file="{esc(Path(path).name)}" '
        f'src="data:image/png;base64,{data}"><figcaption>{esc(caption)}</figcaption></figure>'
    )


def table(rows: Sequence[Mapping[str, Any]], columns: Sequence[tuple[str, str]], css_class: str = "",
          row_class: Callable[[Mapping[str, Any]], str] | None = None) -> str:
    """An HTML table of ``rows``; ``columns`` are ``(key, header)`` pairs; ``row_class`` gives a
    row's CSS class (e.g. ``failed``, shaded red), or an empty string for none."""
    head = "".join(f"<th>{esc(h)}</th>" for _, h in columns)
    body = []
    for row in rows:
        cells = []
        for key, _ in columns:
            v = row.get(key)
            num = isinstance(v, (int, float)) and not isinstance(v, bool)
            cells.append(f'<td class="num">{esc(fmt(v))}</td>' if num else f"<td>{esc(fmt(v))}</td>")
        rc = row_class(row) if row_class else ""
        body.append((f'<tr class="{esc(rc)}">' if rc else "<tr>") + "".join(cells) + "</tr>")
    cls = f' class="{esc(css_class)}"' if css_class else ""
    return f"<table{cls}><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def page(title: str, sections: Sequence[str], synthetic: bool) -> str:
    """A complete HTML page: title, the synthetic-data banner when asked, then ``sections``."""
    banner = SYNTHETIC_BANNER if synthetic else ""
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>"
        f"{banner}<h1>{esc(title)}</h1>{''.join(sections)}</body></html>\n"
    )
