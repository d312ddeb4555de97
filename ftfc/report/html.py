"""One report as a self-contained HTML page and its ``report.json``, built side by side.

:class:`Page` collects sections, paragraphs, tables (:mod:`ftfc.report.tables`) and figures
(matplotlib, saved as PNG beside the page and embedded as base64, so the page needs nothing
from outside: no script, no style sheet, no font, no URL) and writes both files at once.
"""

from __future__ import annotations

import base64
import html
import json
import string
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ftfc import __version__  # noqa: E402
from ftfc.core.errors import ReportError  # noqa: E402
from ftfc.experiment.results import write_json  # noqa: E402
from ftfc.report.tables import format_cell  # noqa: E402

__all__ = ["Report", "Page", "REPORT_FORMAT", "HTML_NAME", "JSON_NAME", "FIGURES_DIR", "DPI"]

#: Format tag of ``report.json``.
REPORT_FORMAT = "ftfc-report/1"
#: File names inside a report folder.
HTML_NAME = "report.html"
JSON_NAME = "report.json"
FIGURES_DIR = "figures"
#: Resolution of the figures [dots per inch].
DPI = 110


@dataclass(frozen=True)
class Report:
    """A written report.

    Attributes
    ----------
    folder : Path
        The report folder.
    html : Path
        ``report.html``: self-contained, figures embedded.
    json : Path
        ``report.json``: the tables and figures of the HTML (format :data:`REPORT_FORMAT`).
    figures : tuple of Path
        The PNG files in ``folder/figures``.
    summary : dict
        The content of ``report.json``.
    """

    folder: Path
    html: Path
    json: Path
    figures: tuple[Path, ...]
    summary: dict


_PAGE = string.Template("""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>$title</title>
<style>
body { font-family: sans-serif; margin: 2em auto; max-width: 1100px; color: #222;
       line-height: 1.4; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em 0; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; }
th { background: #f0f0f0; } td:first-child, th:first-child, td.t { text-align: left; }
caption { caption-side: top; text-align: left; font-weight: bold; padding: 0.3em 0; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.85em; color: #444; }
.note { font-size: 0.85em; color: #555; } .bad { color: #a00; } nav a { margin-right: 1em; }
.summary { background: #f6f8fa; border-left: 4px solid #4a7; padding: 0.6em 1em; }
code { background: #f6f6f6; padding: 0 0.2em; }
</style>
</head>
<body>
<h1>$title</h1>
<p class="note">$subtitle</p>
<p class="summary" id="summary">$summary</p>
<nav>$nav</nav>
$body
<p class="note">Written by ftfc $version on $generated from stored results only; the tables
are those of <code>report.json</code>, the figures are also in <code>figures/</code>.</p>
</body>
</html>
""")


class Page:
    """The HTML and the JSON of one report, built side by side so that they cannot disagree."""

    def __init__(self, kind: str, title: str, subtitle: str, folder: Path) -> None:
        self.kind = kind
        self.title = title
        self.subtitle = subtitle
        self.folder = Path(folder)
        self.fig_dir = self.folder / FIGURES_DIR
        self.fig_dir.mkdir(parents=True, exist_ok=True)
        self.parts: list[str] = []
        self.sections: list[tuple[str, str]] = []
        self.tables: dict[str, dict] = {}
        self.figures: list[dict] = []
        self.figure_paths: list[Path] = []
        self.notes: list[str] = []
        self.summary_text = ""

    def section(self, anchor: str, heading: str) -> None:
        """Start a section (listed in the navigation bar)."""
        self.sections.append((anchor, heading))
        self.parts.append(f'<h2 id="{anchor}">{html.escape(heading)}</h2>')

    def text(self, text: str, cls: str = "") -> None:
        """A paragraph (escaped)."""
        c = f' class="{cls}"' if cls else ""
        self.parts.append(f"<p{c}>{html.escape(text)}</p>")

    def table(self, table_id: str, table: dict) -> None:
        """A table of :func:`ftfc.report.tables.make_table`, stored under ``table_id``."""
        if table_id in self.tables:
            raise ReportError(f"two tables named {table_id!r} in one report")
        self.tables[table_id] = table
        head = "".join(
            f"<th>{html.escape(c)}{' [' + html.escape(u) + ']' if u else ''}</th>"
            for c, u in zip(table["columns"], table["units"]))
        def cell(v) -> str:
            cls = ' class="t"' if isinstance(v, str) else ""  # text left, numbers right
            return f"<td{cls}>{html.escape(format_cell(v))}</td>"

        body = "\n".join("<tr>" + "".join(cell(v) for v in r) + "</tr>" for r in table["rows"])
        if not table["rows"]:
            body = f'<tr><td colspan="{len(table["columns"])}">(none)</td></tr>'
        self.parts.append(f'<table id="{table_id}"><caption>{html.escape(table["title"])}</caption>'
                          f"<thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table>")
        if table.get("note"):
            self.text(table["note"], "note")

    def figure(self, name: str, fig: plt.Figure, caption: str) -> Path:
        """Save a matplotlib figure as ``figures/<name>.png`` and embed it."""
        path = self.fig_dir / f"{name}.png"
        fig.savefig(path, dpi=DPI)
        plt.close(fig)
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        self.figures.append({"name": name, "file": f"{FIGURES_DIR}/{name}.png", "caption": caption})
        self.figure_paths.append(path)
        self.parts.append(f'<figure id="fig-{name}"><img alt="{html.escape(caption)}" '
                          f'src="data:image/png;base64,{data}"><figcaption>{html.escape(caption)}'
                          "</figcaption></figure>")
        return path

    def write(self, summary: dict) -> Report:
        """Write ``report.html`` and ``report.json``; ``summary`` goes into the JSON."""
        nav = "".join(f'<a href="#{a}">{html.escape(h)}</a>' for a, h in self.sections)
        generated = time.strftime("%Y-%m-%d %H:%M:%S %Z")
        doc = _PAGE.substitute(title=html.escape(self.title), subtitle=html.escape(self.subtitle),
                               summary=html.escape(self.summary_text), nav=nav,
                               body="\n".join(self.parts), version=__version__,
                               generated=generated)
        out = {"format": REPORT_FORMAT, "kind": self.kind, "title": self.title,
               "ftfc_version": __version__, "generated": generated, **summary,
               "summary_text": self.summary_text,
               "notes": self.notes, "tables": self.tables, "figures": self.figures}
        html_path = self.folder / "report.html"
        html_path.write_text(doc, encoding="utf-8")
        json_path = write_json(self.folder / JSON_NAME, out)
        return Report(self.folder, html_path, json_path, tuple(self.figure_paths),
                      json.loads(json_path.read_text()))
