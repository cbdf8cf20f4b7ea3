"""report.html: the reproduction report as one self-contained page.

The same text as report.md (Python-Markdown with its tables extension), the
figures inline as data URIs, each with the anchor the thesis rows link to,
every table sortable by a click on its header (numbers as numbers), the
verdict at the top.  No file beside it is needed: it can be mailed or
attached to a CI run as it is.
"""
from __future__ import annotations

import base64
import html
import pathlib
import re

import markdown

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 76rem; margin: 2rem auto; padding: 0 1rem;
       line-height: 1.45; color: #1b1b1b; }
h1 { font-size: 1.7rem; } h2 { margin-top: 2.2rem; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #c8c8c8; padding: 0.25rem 0.5rem; vertical-align: top; }
th { background: #eef1f5; cursor: pointer; user-select: none; }
th[data-order="asc"]::after { content: " \\25B2"; } th[data-order="desc"]::after { content: " \\25BC"; }
tr:nth-child(even) td { background: #fafafa; }
figure { margin: 1.5rem 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.85rem; color: #555; }
.glance { display: flex; gap: 1rem; } .glance figure { flex: 1; margin: 0.5rem 0; }
:target { outline: 3px solid #f0b400; }
code { background: #f2f2f2; padding: 0 0.2rem; }
"""

#: sorts a table by the column whose header is clicked (again: the other way);
#: a cell that reads as a number (units and signs allowed) sorts as one
_SORT = """
function hm440Key(text) {
  const m = text.replace(/\\u2212/g, "-").match(/^\\s*([-+]?\\d*\\.?\\d+(?:[eE][-+]?\\d+)?)/);
  return m ? [0, parseFloat(m[1])] : [1, text.trim().toLowerCase()];
}
function hm440Sort(th) {
  const table = th.closest("table"), body = table.tBodies[0];
  const col = Array.from(th.parentNode.children).indexOf(th);
  const asc = th.dataset.order !== "asc";
  table.querySelectorAll("th").forEach(h => delete h.dataset.order);
  th.dataset.order = asc ? "asc" : "desc";
  const rows = Array.from(body.rows);
  rows.sort((a, b) => {
    const x = hm440Key(a.cells[col].textContent), y = hm440Key(b.cells[col].textContent);
    const c = x[0] - y[0] || (x[1] < y[1] ? -1 : x[1] > y[1] ? 1 : 0);
    return asc ? c : -c;
  });
  rows.forEach(r => body.appendChild(r));
}
document.querySelectorAll("table th").forEach(th =>
  th.addEventListener("click", () => hm440Sort(th)));
"""


def _inline(match: re.Match, root: pathlib.Path) -> str:
    """<img alt="..." src="figures/x.png"> -> a figure with the PNG inline and
    its anchor (the stem), the caption its file name; a glance figure (the
    report's top, with a width) has no anchor: its copy in the Figures
    section keeps it."""
    src, alt = match.group("src"), match.group("alt")
    data = base64.b64encode((root / src).read_bytes()).decode("ascii")
    stem = pathlib.Path(src).stem
    anchor = f' id="{html.escape(stem)}"' if match.group("glance") is None else ""
    return (f'<figure{anchor}><img src="data:image/png;base64,{data}" '
            f'alt="{html.escape(alt)}"><figcaption>{html.escape(pathlib.Path(src).name)}'
            "</figcaption></figure>")


def render(md_text: str, root: pathlib.Path, title: str = "HM440 reproduction report") -> str:
    """The page of ``md_text``, its images (paths relative to ``root``) inline."""
    # the anchors report.md carries for markdown viewers: the figure holds its id here
    md_text = re.sub(r'<a id="[^"]+"></a>\n', "", md_text)
    body = markdown.markdown(md_text, extensions=["tables"], output_format="html")
    # the glance's figures (raw HTML at the top) are shown again in the Figures
    # section, which keeps their anchors
    body = re.sub(r'<img alt="(?P<alt>[^"]*)" src="(?P<src>[^"]+\.png)"(?P<glance> width="[^"]*")?'
                  r'\s*/?>', lambda m: _inline(m, root), body)
    body = re.sub(r"<p>(<figure .*?</figure>)\s*<em>[^<]*</em></p>", r"\1", body, flags=re.S)
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head>\n"
            f"<body>\n{body}\n<script>{_SORT}</script>\n</body></html>\n")


def write_html(path: pathlib.Path, md_text: str, root: pathlib.Path) -> pathlib.Path:
    path.write_text(render(md_text, root), encoding="utf-8")
    return path
