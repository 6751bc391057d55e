"""HTML pieces of the offline reports (run reports, comparisons, sweep pages): one style sheet,
a page, a table, an embedded PNG figure, relative links and the atomic write of the file."""

from __future__ import annotations

import base64
import html
import os
from collections.abc import Iterable
from pathlib import Path
from urllib.parse import quote

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

_CSS = """
body { font-family: "DejaVu Sans", Helvetica, Arial, sans-serif; color: #222; margin: 0 auto;
       max-width: 1180px; padding: 12px 20px 40px; line-height: 1.4; }
h1 { font-size: 22px; margin: 8px 0 4px; } h2 { font-size: 18px; margin: 22px 0 8px;
     border-bottom: 1px solid #ddd; }
.sub { color: #555; margin: 0 0 10px; }
table { border-collapse: collapse; font-size: 13px; margin: 4px 0 8px; }
th, td { border: 1px solid #ccc; padding: 2px 8px; vertical-align: top; text-align: left; }
th { background: #eef1f5; }
td.num { text-align: right; font-family: "DejaVu Sans Mono", monospace; white-space: nowrap; }
tr.changed td { background: #fff4cc; }
figure { margin: 10px 0 18px; } figcaption { color: #555; font-size: 13px; }
img, video { max-width: 100%; height: auto; }
.pair { display: grid; grid-template-columns: 1fr 1fr; gap: 14px; }
.note { color: #8a4b00; }
"""


def escape(x: object) -> str:
    """``str(x)`` escaped for HTML text and attribute values."""
    return html.escape(str(x), quote=True)


def relative_href(target: Path, base: Path) -> str:
    """A URL-quoted link to ``target`` relative to the folder ``base``."""
    return quote(os.path.relpath(target, base).replace(os.sep, "/"))


def html_page(title: str, body: str) -> str:
    """A whole HTML document with the reports' style sheet around ``body`` (HTML)."""
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n{body}\n"
            "</body>\n</html>\n")


def html_table(headers: list[str], rows: list[list[str]], *, table_id: str = "",
               row_classes: list[str] | None = None, num_cols: Iterable[int] = ()) -> str:
    """An HTML table; cells are already-escaped HTML, headers plain text."""
    nums = set(num_cols)
    tid = f' id="{table_id}"' if table_id else ""
    h = "".join(f"<th>{escape(x)}</th>" for x in headers)
    body = []
    for i, r in enumerate(rows):
        cls = f' class="{row_classes[i]}"' if row_classes and row_classes[i] else ""
        cells = "".join(f'<td class="num">{c}</td>' if j in nums else f"<td>{c}</td>"
                        for j, c in enumerate(r))
        body.append(f"<tr{cls}>{cells}</tr>")
    return f"<table{tid}>\n<thead><tr>{h}</tr></thead>\n<tbody>\n" + "\n".join(body) + \
        "\n</tbody>\n</table>"


def figure_html(png: Path) -> str:
    """The PNG file embedded as base64 with its name as caption (a note if it is not a PNG)."""
    data = png.read_bytes()
    if not data.startswith(PNG_SIGNATURE):
        return (f'<figure><p class="note">{escape(png.name)}: not a PNG image '
                f"({len(data)} bytes), not shown.</p></figure>")
    b64 = base64.b64encode(data).decode("ascii")
    return (f'<figure><img alt="{escape(png.name)}" src="data:image/png;base64,{b64}">'
            f"<figcaption>{escape(png.name)}</figcaption></figure>")


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
