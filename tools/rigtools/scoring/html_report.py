"""Self-contained HTML pages: a run's report.html, reproduction/REPORT.html
(both from the Markdown the reports already write, with every figure embedded
as base64 so that one file is the whole page) and runs/index.html, the list
of every run with its headline figures.

The Markdown is the small subset the reports use: headings, paragraphs,
bullet lists, pipe tables, images on a line of their own, **bold**, `code`
and [links](href). A small script on each page counts the figures that
loaded (`data-figures-loaded` / `data-figures-broken` on <body>), which the
browser test reads."""
from __future__ import annotations

import base64
import html
import json
import re
from datetime import datetime
from pathlib import Path

from .results import fmt

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; padding: 0 1em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; }
th { background: #eef; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.3em 0; }
figure { margin: 1em 0; }
figcaption { font-size: 0.9em; color: #555; }
code { background: #f4f4f4; padding: 0 0.2em; }
.bad { color: #b00; font-weight: bold; }
.good { color: #070; }
"""

SCRIPT = """
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images), ok = 0;
  imgs.forEach(function (im) { if (im.complete && im.naturalWidth > 0) ok += 1; });
  document.body.setAttribute('data-figures-loaded', String(ok));
  document.body.setAttribute('data-figures-broken', String(imgs.length - ok));
});
"""

IMAGE_LINE = re.compile(r"!\[([^\]]*)\]\(([^)]+)\)")
NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?( \(.*\))?")


def inline(text: str) -> str:
    """Escapes text and renders **bold**, `code` and [text](href)."""
    out, pos = [], 0
    pattern = re.compile(r"\*\*(.+?)\*\*|`([^`]+)`|\[([^\]]+)\]\(([^)\s]+)\)")
    for m in pattern.finditer(text):
        out.append(html.escape(text[pos:m.start()]))
        if m.group(1) is not None:
            inner = m.group(1)
            cls = ' class="bad"' if inner.lower().startswith(("missed", "limit", "fail")) else ""
            out.append(f"<strong{cls}>{inline(inner)}</strong>")
        elif m.group(2) is not None:
            out.append(f"<code>{html.escape(m.group(2))}</code>")
        else:
            out.append(f'<a href="{html.escape(m.group(4), quote=True)}">{inline(m.group(3))}</a>')
        pos = m.end()
    out.append(html.escape(text[pos:]))
    return "".join(out)


def data_uri(file: Path) -> str | None:
    if not file.is_file():
        return None
    kind = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg"}.get(file.suffix.lower(), "image/png")
    return f"data:{kind};base64," + base64.b64encode(file.read_bytes()).decode("ascii")


def figure(alt: str, src: str, base: Path) -> str:
    uri = data_uri(base / src)
    if uri is None:     # shown, and counted as broken by the page's script
        return f'<figure><img alt="{html.escape(alt)} (missing: {html.escape(src)})" src="{html.escape(src)}">' \
               f"<figcaption class=\"bad\">missing figure {html.escape(src)}</figcaption></figure>"
    return f'<figure><img alt="{html.escape(alt, quote=True)}" src="{uri}"><figcaption>{inline(alt)}</figcaption></figure>'


def table(rows: list[str]) -> str:
    cells = [[c.strip() for c in r.strip().strip("|").split("|")] for r in rows]
    head, body = cells[0], [r for r in cells[1:] if not all(set(c) <= set("-: ") for c in r)]
    out = ["<table>", "<tr>" + "".join(f"<th>{inline(c)}</th>" for c in head) + "</tr>"]
    for r in body:
        out.append("<tr>" + "".join(f'<td{" class=num" if NUMBER.fullmatch(c) else ""}>{inline(c)}</td>'
                                     for c in r) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def markdown_to_html(md: str, base: Path) -> str:
    """The body HTML of the Markdown subset the reports write; images embedded from `base`."""
    out: list[str] = []
    lines = md.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        if not stripped:
            i += 1
        elif stripped.startswith("#"):
            level = min(len(stripped) - len(stripped.lstrip("#")), 6)
            out.append(f"<h{level}>{inline(stripped[level:].strip())}</h{level}>")
            i += 1
        elif stripped.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].strip().startswith("|"):
                rows.append(lines[i])
                i += 1
            out.append(table(rows))
        elif stripped.startswith(("* ", "- ")):
            items = []
            while i < len(lines) and lines[i].strip().startswith(("* ", "- ")):
                items.append(f"<li>{inline(lines[i].strip()[2:])}</li>")
                i += 1
            out.append("<ul>" + "".join(items) + "</ul>")
        elif IMAGE_LINE.fullmatch(stripped):
            while i < len(lines) and IMAGE_LINE.fullmatch(lines[i].strip()):
                m = IMAGE_LINE.fullmatch(lines[i].strip())
                out.append(figure(m.group(1), m.group(2), base))
                i += 1
        else:
            para = []
            while i < len(lines) and lines[i].strip() and not lines[i].strip().startswith(("#", "|", "* ", "- ")) \
                    and not IMAGE_LINE.fullmatch(lines[i].strip()):
                para.append(lines[i].strip())
                i += 1
            out.append(f"<p>{inline(' '.join(para))}</p>")
    return "\n".join(out)


def page(title: str, body: str) -> str:
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            f"<style>{STYLE}</style><script>{SCRIPT}</script></head>\n<body>\n{body}\n</body></html>\n")


def write_html(md_file: Path, out: Path, title: str) -> Path:
    """report.md → report.html (and REPORT.md → REPORT.html) beside it."""
    out.write_text(page(title, markdown_to_html(md_file.read_text(), md_file.parent)))
    return out


# --- runs/index.html ----------------------------------------------------------------------------

def headline(run_dir: Path) -> dict:
    """What index.html shows of one run folder."""
    results_file, launch = run_dir / "results.json", run_dir / "rig.json"
    results = json.loads(results_file.read_text()) if results_file.exists() else []
    info = json.loads(launch.read_text()) if launch.exists() else {}
    try:
        started = datetime.strptime(run_dir.name[:15], "%Y%m%d-%H%M%S").strftime("%Y-%m-%d %H:%M:%S")
    except ValueError:
        started = run_dir.name
    logs = sorted(p.name for p in run_dir.iterdir() if p.name.endswith((".lcmlog", ".lcmlog.zst")))
    size = sum(f.stat().st_size for f in run_dir.rglob("*") if f.is_file() and not f.is_symlink())
    return {"name": run_dir.name, "started": started, "rig": info.get("rig", results[0]["rig"] if results else "?"),
            "law": info.get("law", results[0]["law"] if results else "?"), "results": results,
            "report": (run_dir / "report.html").exists(), "logs": logs,
            "mcap": sorted(p.name for p in run_dir.glob("*.mcap")), "bytes": size}


def write_index(runs_dir: Path) -> Path:
    """runs/index.html: every run folder, newest first, with its headline figures."""
    from ..logs.clean import run_folders
    runs_dir = Path(runs_dir)
    rows = []
    for run_dir in reversed(run_folders(runs_dir)):
        h = headline(run_dir)
        name = html.escape(h["name"])
        link = f'<a href="{name}/report.html">{name}</a>' if h["report"] else name
        tasks = "<br>".join(
            f"{html.escape(r['task'])}: final {fmt(r.get('final_error_px'), '{:.3f}')} px, "
            f"rms {fmt(r.get('rms_error_px'), '{:.3f}')} px / {fmt(r.get('rms_error_mm'), '{:.2f}')} mm"
            for r in h["results"]) or '<span class="bad">no results (failed or stopped)</span>'
        files = " ".join(f'<a href="{name}/{html.escape(f)}">{html.escape(f)}</a>' for f in h["logs"] + h["mcap"])
        rows.append(f"<tr><td>{link}</td><td>{h['started']}</td><td>{html.escape(h['rig'])}</td>"
                    f"<td>{html.escape(h['law'])}</td><td>{tasks}</td><td class=num>{h['bytes'] / 1e6:.1f}</td>"
                    f"<td>{files}</td></tr>")
    body = [f"<h1>Runs in {html.escape(str(runs_dir))}</h1>",
            f"<p>{len(rows)} run folders, newest first. Written by <code>rig report</code> and "
            "<code>rig clean</code>; a run's name opens its report.</p>",
            "<table><tr><th>run</th><th>started</th><th>rig</th><th>law</th><th>tasks (headline figures)</th>"
            "<th>MB</th><th>files</th></tr>", *rows, "</table>"]
    out = runs_dir / "index.html"
    out.write_text(page(f"Runs: {runs_dir.name}", "\n".join(body)))
    return out
