"""A self-contained HTML page from the Markdown the studies' reports are written in.

The reports use a small, fixed part of Markdown: ATX headings (``#`` .. ``######``), paragraphs,
``-`` lists, pipe tables (a header row, a ``|---|`` row, body rows), images alone on their line
(``![caption](path)``) and, inline, ``**bold**``, ``*emphasis*`` and ```code```.  `render_page` turns exactly that
into one HTML file a browser opens with no network: figures embedded as base64 PNG
(``data:`` URIs), the style and a few lines of sorting script inline, a contents list of the
second-level headings.  Anything else passes through as text (HTML-escaped), never as markup.

Why not the `markdown` package from PyPI: its core has no tables (an extension does) and no
figure captions, the page still needs the embedding, the wrapper and the script around it, and
a dependency of the package for ~150 lines of code that the report's own tests pin down
(tests/test_report_html.py) is not a good trade.  The output is deterministic: the same Markdown
and figures give the same bytes.

The page is meant for a laptop screen: a max-width column, tables in a horizontally scrolling
box with sticky header cells, sortable by a click on a header (numbers by value, the rest as
text; a second click reverses), figures scaled to the column with their caption below.
"""

from __future__ import annotations

import base64
import html
import re
from typing import Mapping

__all__ = ["render_page", "render_body", "slug"]

_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; line-height: 1.5; color: #1d1d1f;
       margin: 0; background: #fafafa; }
main { max-width: 72rem; margin: 0 auto; padding: 1rem 1.5rem 4rem; background: #fff; }
h1 { font-size: 1.7rem; } h2 { font-size: 1.35rem; border-bottom: 1px solid #ddd; padding-bottom: .2rem;
     margin-top: 2.2rem; } h3 { font-size: 1.12rem; margin-top: 1.6rem; } h4, h5, h6 { font-size: 1rem; }
code { font-family: ui-monospace, "SFMono-Regular", Menlo, Consolas, monospace; font-size: .88em;
       background: #f2f2f4; padding: 0 .2em; border-radius: 3px; }
.table-wrap { overflow: auto; max-height: 80vh; margin: .8rem 0; border: 1px solid #ddd; }
table { border-collapse: collapse; font-size: .84rem; min-width: 100%; }
th, td { padding: .25rem .5rem; border-bottom: 1px solid #eee; text-align: left; vertical-align: top; }
th { position: sticky; top: 0; background: #f0f2f5; cursor: pointer; white-space: nowrap; z-index: 1; }
th[aria-sort="ascending"]::after { content: " \\25B2"; } th[aria-sort="descending"]::after { content: " \\25BC"; }
tbody tr:nth-child(even) { background: #fbfbfc; }
figure { margin: 1.2rem 0; } figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: .88rem; color: #444; margin-top: .3rem; }
nav.contents { font-size: .92rem; background: #f6f7f9; padding: .5rem 1rem; border-radius: 4px; }
nav.contents ol { margin: .3rem 0; padding-left: 1.4rem; }
"""

# Click a header to sort its table by that column: numbers (the leading number of a cell, so
# "12 [5, 30] (2/20)" sorts as 12) by value, cells without one after them, as text.
_SCRIPT = """
document.querySelectorAll("table").forEach(function (table) {
  table.querySelectorAll("th").forEach(function (header, column) {
    header.addEventListener("click", function () {
      var body = table.tBodies[0];
      var ascending = header.getAttribute("aria-sort") !== "ascending";
      table.querySelectorAll("th").forEach(function (h) { h.removeAttribute("aria-sort"); });
      header.setAttribute("aria-sort", ascending ? "ascending" : "descending");
      var key = function (row) {
        var text = row.cells[column] ? row.cells[column].textContent.trim() : "";
        var match = text.match(/^[-+]?(\\d+\\.?\\d*|\\.\\d+)(e[-+]?\\d+)?/i);
        return match ? [0, parseFloat(match[0]), text] : [1, 0, text];
      };
      var rows = Array.prototype.slice.call(body.rows);
      rows.sort(function (a, b) {
        var x = key(a), y = key(b);
        var order = x[0] - y[0] || x[1] - y[1] || x[2].localeCompare(y[2]);
        return ascending ? order : -order;
      });
      rows.forEach(function (row) { body.appendChild(row); });
    });
  });
});
"""

_IMAGE = re.compile(r"^!\[(?P<caption>[^\]]*)\]\((?P<src>[^)\s]+)\)\s*$")
_HEADING = re.compile(r"^(?P<level>#{1,6})\s+(?P<text>.*?)\s*#*\s*$")
_SEPARATOR = re.compile(r"^\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")
_INLINE = re.compile(r"`(?P<code>[^`]+)`|\*\*(?P<bold>.+?)\*\*|(?<![\w*])\*(?P<em>[^*\s](?:[^*]*[^*\s])?)\*(?![\w*])")


def slug(text: str) -> str:
    """An id for a heading: lower case, runs of other characters as one hyphen."""
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"


def _inline(text: str) -> str:
    """Escape `text` and render ```code```, ``**bold**`` and ``*emphasis*`` (nothing else is markup)."""
    out, position = [], 0
    for match in _INLINE.finditer(text):
        out.append(html.escape(text[position:match.start()], quote=False))
        if match.group("code") is not None:
            out.append(f"<code>{html.escape(match.group('code'), quote=False)}</code>")
        elif match.group("em") is not None:
            out.append(f"<em>{_inline(match.group('em'))}</em>")
        else:
            out.append(f"<strong>{_inline(match.group('bold'))}</strong>")
        position = match.end()
    out.append(html.escape(text[position:], quote=False))
    return "".join(out)


def _cells(line: str) -> list[str]:
    line = line.strip()
    if line.startswith("|"):
        line = line[1:]
    if line.endswith("|"):
        line = line[:-1]
    return [cell.strip() for cell in line.split("|")]


def _table(lines: list[str]) -> str:
    header = _cells(lines[0])
    rows = [_cells(line) for line in lines[2:]]
    head = "".join(f'<th scope="col">{_inline(cell)}</th>' for cell in header)
    body = "\n".join("<tr>" + "".join(f"<td>{_inline(cell)}</td>" for cell in row) + "</tr>" for row in rows)
    return f'<div class="table-wrap"><table>\n<thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody></table></div>'


def _figure(caption: str, src: str, figures: Mapping[str, bytes]) -> str:
    if src not in figures:
        raise ValueError(f"the report shows the figure {src!r}, which was not given")
    data = base64.b64encode(figures[src]).decode("ascii")
    alt = html.escape(caption, quote=True)
    return (f'<figure><img src="data:image/png;base64,{data}" alt="{alt}">'
            f"<figcaption>{_inline(caption)}</figcaption></figure>")


def render_body(markdown: str, figures: Mapping[str, bytes] | None = None) -> tuple[str, list[tuple[str, str]]]:
    """The HTML of `markdown`'s blocks and the (id, text) of its second-level headings.

    `figures` maps each image path the Markdown shows to its PNG bytes; an image whose path is
    not there is a `ValueError` (a page with a broken figure is never written)."""
    figures = dict(figures or {})
    lines = markdown.splitlines()
    blocks: list[str] = []
    contents: list[tuple[str, str]] = []
    used_ids: dict[str, int] = {}
    index = 0
    while index < len(lines):
        line = lines[index]
        if not line.strip():
            index += 1
            continue
        heading = _HEADING.match(line)
        if heading:
            level, text = len(heading.group("level")), heading.group("text")
            ident = slug(text)
            used_ids[ident] = used_ids.get(ident, 0) + 1
            if used_ids[ident] > 1:
                ident = f"{ident}-{used_ids[ident]}"
            if level == 2:
                contents.append((ident, text))
            blocks.append(f'<h{level} id="{ident}">{_inline(text)}</h{level}>')
            index += 1
            continue
        image = _IMAGE.match(line.strip())
        if image:
            blocks.append(_figure(image.group("caption"), image.group("src"), figures))
            index += 1
            continue
        if line.lstrip().startswith("|") and index + 1 < len(lines) and _SEPARATOR.match(lines[index + 1].strip()):
            end = index + 2
            while end < len(lines) and lines[end].lstrip().startswith("|"):
                end += 1
            blocks.append(_table(lines[index:end]))
            index = end
            continue
        if re.match(r"^\s*[-*] ", line):
            items: list[str] = []
            while index < len(lines) and lines[index].strip():
                current = lines[index]
                if re.match(r"^\s*[-*] ", current):
                    items.append(re.sub(r"^\s*[-*] ", "", current))
                else:
                    items[-1] += " " + current.strip()
                index += 1
            blocks.append("<ul>\n" + "\n".join(f"<li>{_inline(item)}</li>" for item in items) + "\n</ul>")
            continue
        paragraph = []
        while index < len(lines) and lines[index].strip() and not _HEADING.match(lines[index]) \
                and not lines[index].lstrip().startswith("|") and not _IMAGE.match(lines[index].strip()) \
                and not re.match(r"^\s*[-*] ", lines[index]):
            paragraph.append(lines[index].strip())
            index += 1
        blocks.append(f"<p>{_inline(' '.join(paragraph))}</p>")
    return "\n".join(blocks), contents


def render_page(markdown: str, *, title: str, figures: Mapping[str, bytes] | None = None) -> str:
    """One self-contained HTML page of `markdown` (see the module docstring)."""
    body, contents = render_body(markdown, figures)
    nav = ""
    if len(contents) > 1:
        items = "\n".join(f'<li><a href="#{ident}">{_inline(text)}</a></li>' for ident, text in contents)
        nav = f'<nav class="contents"><strong>Contents</strong><ol>\n{items}\n</ol></nav>\n'
    head_end = body.find("</h1>")
    if head_end >= 0 and nav:
        body = body[:head_end + 5] + "\n" + nav + body[head_end + 5:]
    elif nav:
        body = nav + body
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{html.escape(title, quote=False)}</title>\n<link rel=\"icon\" href=\"data:,\">\n"
            f"<style>{_STYLE}</style>\n</head>\n<body>\n<main>\n{body}\n</main>\n"
            f"<script>{_SCRIPT}</script>\n</body>\n</html>\n")
