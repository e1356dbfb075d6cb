"""The reproduction report as one static HTML page (``reproduction/index.html``).

It is written from the same Markdown as ``index.md`` (the subset the report uses:
headings, paragraphs, bullet lists, pipe tables, images, links, ``code`` and **bold**),
works offline (CSS and the few lines of JavaScript are inline; figures are relative
paths), has a table of contents, and its summary tables sort by a click on a column
header (every table: the quantities and scenes summary first). On load, the page checks itself — every image decoded, every internal link
pointing at an element of the page — and records the result in the ``data-check``
attribute of ``<body>`` and in its footer; the browser test reads it there.
"""

from __future__ import annotations

import html
import re
from pathlib import Path

__all__ = ["markdown_to_html", "write_html", "slug"]

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;max-width:76rem;margin:0 auto;
padding:1rem 2rem;line-height:1.45;color:#222}
h1{font-size:1.6rem}h2{font-size:1.3rem;border-bottom:1px solid #ccc;margin-top:2.2rem}
table{border-collapse:collapse;margin:.6rem 0;font-size:.86rem}
th,td{border:1px solid #ccc;padding:.25rem .45rem;vertical-align:top}
th{background:#f0f0f0}table.sortable th{cursor:pointer}
table.sortable th:after{content:" \\2195";color:#999}
img{max-width:100%;height:auto;border:1px solid #eee}
code{background:#f5f5f5;padding:0 .2rem}
nav.toc{background:#fafafa;border:1px solid #ddd;padding:.4rem 1rem;font-size:.9rem;columns:3}
nav.toc a{display:block}
.agrees{color:#185c18;font-weight:600}.disagrees{color:#a00;font-weight:600}
.undetermined{color:#8a5a00;font-weight:600}.explained{color:#1d4f91;font-weight:600}
td{max-width:28rem;overflow-wrap:break-word}
footer{margin-top:3rem;color:#666;font-size:.85rem}
"""

_JS = """
window.__errors=[];window.addEventListener('error',e=>window.__errors.push(String(e.message)));
const _ce=console.error;console.error=function(...a){window.__errors.push(a.join(' '));_ce.apply(console,a)};
function sortTable(th){const table=th.closest('table');const idx=[...th.parentNode.children].indexOf(th);
const body=table.tBodies[0];const rows=[...body.rows];const asc=th.dataset.asc!=='1';
const key=r=>{const t=r.cells[idx]?r.cells[idx].innerText.trim():'';const x=parseFloat(t);
return isNaN(x)?t.toLowerCase():x};
rows.sort((a,b)=>{const ka=key(a),kb=key(b);if(typeof ka===typeof kb){return (ka>kb?1:ka<kb?-1:0)*(asc?1:-1)}
return (typeof ka==='number'?-1:1)*(asc?1:-1)});
rows.forEach(r=>body.appendChild(r));th.dataset.asc=asc?'1':'0'}
document.querySelectorAll('table.sortable th').forEach(th=>th.addEventListener('click',()=>sortTable(th)));
window.addEventListener('load',()=>{
const imgs=[...document.images];const bad=imgs.filter(i=>!(i.complete&&i.naturalWidth>0)).map(i=>i.getAttribute('src'));
const links=[...document.querySelectorAll('a[href^="#"]')];
const dead=links.filter(a=>!document.getElementById(decodeURIComponent(a.getAttribute('href').slice(1)))).map(a=>a.getAttribute('href'));
const ok=bad.length===0&&dead.length===0&&window.__errors.length===0;
document.body.dataset.check=JSON.stringify({ok:ok,images:imgs.length,broken_images:bad,links:links.length,
dead_links:dead,errors:window.__errors});
const f=document.getElementById('check');
if(f){f.textContent=ok?`All ${imgs.length} figures loaded; all ${links.length} internal links resolve.`
:`Broken figures: ${bad.join(', ')||'none'}; dead links: ${dead.join(', ')||'none'}.`}});
"""


def slug(text: str) -> str:
    """Anchor of a heading (GitHub's rule for our headings: lower case, spaces → '-')."""
    text = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return text.replace(" ", "-")


def _inline(text: str) -> str:
    """Inline Markdown → HTML (code, images, links, bold, status words)."""
    parts = re.split(r"(`[^`]*`)", text)
    out = []
    for part in parts:
        if part.startswith("`") and part.endswith("`") and len(part) >= 2:
            out.append(f"<code>{html.escape(part[1:-1])}</code>")
            continue
        s = html.escape(part, quote=False)
        s = re.sub(
            r"!\[([^\]]*)\]\(([^)]+)\)",
            lambda m: (
                f'<img alt="{html.escape(m.group(1))}" src="{html.escape(m.group(2))}" '
                'loading="eager">'
            ),
            s,
        )
        s = re.sub(
            r"\[([^\]]+)\]\(([^)]+)\)",
            lambda m: f'<a href="{html.escape(m.group(2))}">{m.group(1)}</a>',
            s,
        )
        s = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", s)
        s = re.sub(r"(?<![\w*])\*([^*\s][^*]*)\*(?![\w*])", r"<em>\1</em>", s)
        s = re.sub(
            r"(?<![-\w])(agrees|disagrees|undetermined|explained)(?![-\w])",
            r'<span class="\1">\1</span>',
            s,
        )
        out.append(s)
    return "".join(out)


def _split_row(line: str) -> list[str]:
    body = line.strip()[1:-1] if line.strip().endswith("|") else line.strip()[1:]
    cells, cur, esc = [], "", False
    for ch in body:
        if esc:
            cur += ch
            esc = False
        elif ch == "\\":
            esc = True
        elif ch == "|":
            cells.append(cur.strip())
            cur = ""
        else:
            cur += ch
    cells.append(cur.strip())
    return cells


def markdown_to_html(md: str, *, title: str = "pde-granular reproduction") -> str:
    """Convert the report's Markdown to a complete HTML page."""
    lines = md.splitlines()
    body: list[str] = []
    toc: list[tuple[str, str]] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        m = re.match(r"^(#{1,4})\s+(.*)", line)
        if m:
            level, text = len(m.group(1)), m.group(2).strip()
            anchor = slug(text)
            if level == 2:
                toc.append((anchor, text))
            body.append(f'<h{level} id="{anchor}">{_inline(text)}</h{level}>')
            i += 1
            continue
        if line.lstrip().startswith("|"):
            rows = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append(lines[i])
                i += 1
            header = _split_row(rows[0])
            data = [r for r in rows[1:] if not re.match(r"^\|[\s\-:|]+\|?$", r.strip())]
            cls = ' class="sortable"'
            out = [
                f"<table{cls}><thead><tr>"
                + "".join(f"<th>{_inline(c)}</th>" for c in header)
                + "</tr></thead><tbody>"
            ]
            for r in data:
                out.append(
                    "<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in _split_row(r)) + "</tr>"
                )
            out.append("</tbody></table>")
            body.append("\n".join(out))
            continue
        if re.match(r"^\s*[-*]\s+", line):
            items = []
            while i < len(lines) and re.match(r"^\s*[-*]\s+", lines[i]):
                items.append(re.sub(r"^\s*[-*]\s+", "", lines[i]))
                i += 1
            body.append("<ul>" + "".join(f"<li>{_inline(t)}</li>" for t in items) + "</ul>")
            continue
        para = []
        while (
            i < len(lines)
            and lines[i].strip()
            and not lines[i].lstrip().startswith(("|", "#"))
            and not re.match(r"^\s*[-*]\s+", lines[i])
        ):
            para.append(lines[i].strip())
            i += 1
        body.append(f"<p>{_inline(' '.join(para))}</p>")
    nav = (
        '<nav class="toc"><strong>Contents</strong>'
        + "".join(f'<a href="#{a}">{html.escape(t)}</a>' for a, t in toc)
        + "</nav>"
    )
    first_h1 = next((k for k, b in enumerate(body) if b.startswith("<h1")), -1)
    body.insert(first_h1 + 1, nav)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>\n<body>\n"
        + "\n".join(body)
        + '\n<footer><p id="check">Checking figures and links…</p></footer>\n'
        f"<script>{_JS}</script>\n</body></html>\n"
    )


def write_html(md_path: Path, html_path: Path | None = None) -> Path:
    """Write ``index.html`` beside ``index.md`` (or at `html_path`)."""
    md_path = Path(md_path)
    html_path = Path(html_path) if html_path else md_path.with_suffix(".html")
    html_path.write_text(markdown_to_html(md_path.read_text()), encoding="utf-8")
    return html_path
