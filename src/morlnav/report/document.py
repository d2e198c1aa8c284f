"""A report as sections of paragraphs, tables and figures, written three ways: Markdown
(figures as PNG files beside it), one self-contained HTML page (figures embedded, nothing
referenced outside it) and LaTeX tables in booktabs form.

Text is plain with two marks: ``**bold**`` and ``±``/``—``/Greek letters, which each
writer renders in its own way.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path

from morlnav.files import write_text


@dataclass
class Table:
    """A table: ``header`` and ``rows`` of text; ``label`` names it in LaTeX (``tab:label``)."""

    title: str
    header: list[str]
    rows: list[list[str]]
    label: str
    note: str = ""
    align: str = ""  # one letter per column (l, r, c); default: the first left, the rest right


@dataclass
class Image:
    """A figure: a PNG in the report folder (``path`` relative to it) and its caption."""

    path: str
    caption: str


@dataclass
class Section:
    title: str
    items: list[str | Table | Image] = field(default_factory=list)
    level: int = 2

    def add(self, *items: str | Table | Image) -> Section:
        self.items.extend(items)
        return self


def _align(table: Table) -> str:
    return table.align or "l" + "r" * (len(table.header) - 1)


# ----------------------------------------------------------------------------- Markdown


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def to_markdown(title: str, intro: list[str], sections: list[Section]) -> str:
    out = [f"# {title}", "", *[p + "\n" for p in intro]]
    for s in sections:
        out += [f"{'#' * s.level} {s.title}", ""]
        for item in s.items:
            if isinstance(item, Table):
                align = {"l": ":---", "r": "---:", "c": ":---:"}
                out += [f"**{item.title}**", "", "| " + " | ".join(map(_md_cell, item.header)) + " |",
                        "|" + "|".join(align[a] for a in _align(item)) + "|"]
                out += ["| " + " | ".join(map(_md_cell, row)) + " |" for row in item.rows]
                out += ["", *([item.note, ""] if item.note else [])]
            elif isinstance(item, Image):
                out += [f"![{item.caption}]({item.path})", "", f"*{item.caption}*", ""]
            else:
                out += [item, ""]
    return "\n".join(out)


# ----------------------------------------------------------------------------- HTML

_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 1150px; margin: 2em auto;
       padding: 0 1em; color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #ddd; padding-bottom: .3em; }
h2 { border-bottom: 1px solid #eee; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; margin: .6em 0 1.4em; font-size: 90%; }
caption { text-align: left; font-weight: bold; padding-bottom: .3em; }
th, td { padding: .25em .6em; border-bottom: 1px solid #e3e3e3; }
thead th { border-bottom: 2px solid #999; }
td.r, th.r { text-align: right; } td.l, th.l { text-align: left; } td.c, th.c { text-align: center; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 90%; color: #555; }
p.note { font-size: 90%; color: #555; margin-top: -1em; }
nav ul { columns: 2; }
"""


def _inline(text: str) -> str:
    escaped = html.escape(str(text))
    return re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", escaped)


def _anchor(title: str) -> str:
    return "s-" + re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")


def to_html(title: str, intro: list[str], sections: list[Section], folder: Path) -> str:
    """The page, every figure read from ``folder`` and embedded as a data URI."""
    body = [f"<h1>{html.escape(title)}</h1>", *(f"<p>{_inline(p)}</p>" for p in intro), "<nav><ul>"]
    body += [f'<li><a href="#{_anchor(s.title)}">{html.escape(s.title)}</a></li>' for s in sections if s.level == 2]
    body.append("</ul></nav>")
    for s in sections:
        body.append(f'<h{s.level} id="{_anchor(s.title)}">{html.escape(s.title)}</h{s.level}>')
        for item in s.items:
            if isinstance(item, Table):
                align = _align(item)
                head = "".join(f'<th class="{a}">{_inline(h)}</th>' for h, a in zip(item.header, align, strict=True))
                rows = "".join("<tr>" + "".join(f'<td class="{a}">{_inline(c)}</td>'
                                                for c, a in zip(row, align, strict=True)) + "</tr>"
                               for row in item.rows)
                body.append(f"<table><caption>{_inline(item.title)}</caption><thead><tr>{head}</tr></thead>"
                            f"<tbody>{rows}</tbody></table>")
                if item.note:
                    body.append(f'<p class="note">{_inline(item.note)}</p>')
            elif isinstance(item, Image):
                data = base64.b64encode((folder / item.path).read_bytes()).decode()
                body.append(f'<figure><img alt="{html.escape(item.caption)}" src="data:image/png;base64,{data}">'
                            f"<figcaption>{_inline(item.caption)}</figcaption></figure>")
            else:
                body.append(f"<p>{_inline(item)}</p>")
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
            + "\n".join(body) + "\n</body>\n</html>\n")


# ----------------------------------------------------------------------------- LaTeX

_TEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}
_TEX_SYMBOLS = {"±": r"$\pm$", "—": "---", "–": "--", "−": "$-$", "≥": r"$\geq$", "≤": r"$\leq$", "×": r"$\times$",
                "Δ": r"$\Delta$", "ω": r"$\omega$", "·": r"$\cdot$", "→": r"$\rightarrow$", ">": r"$>$", "<": r"$<$"}


def tex_escape(text: str) -> str:
    out = []
    for ch in str(text):
        out.append(_TEX_SPECIAL.get(ch) or _TEX_SYMBOLS.get(ch) or ch)
    return re.sub(r"\*\*(.+?)\*\*", r"\\textbf{\1}", "".join(out))


def to_latex(tables: list[Table], preamble: str) -> str:
    """Every table as a booktabs ``table`` environment (``\\usepackage{booktabs}``)."""
    out = [f"% {line}" for line in preamble.splitlines()]
    out += ["% Needs \\usepackage{booktabs} (and graphicx for \\resizebox).", ""]
    for t in tables:
        out += ["\\begin{table}[htbp]", "\\centering", f"\\caption{{{tex_escape(t.title)}}}",
                f"\\label{{tab:{t.label}}}", "\\resizebox{\\linewidth}{!}{%",
                f"\\begin{{tabular}}{{{_align(t)}}}", "\\toprule",
                " & ".join(tex_escape(h) for h in t.header) + " \\\\", "\\midrule"]
        out += [" & ".join(tex_escape(c) for c in row) + " \\\\" for row in t.rows]
        out += ["\\bottomrule", "\\end{tabular}}"]
        if t.note:
            out.append(f"\\par\\smallskip{{\\footnotesize {tex_escape(t.note)}}}")
        out += ["\\end{table}", ""]
    return "\n".join(out)


def write_document(folder: Path, title: str, intro: list[str], sections: list[Section], tex_preamble: str
                   ) -> list[Path]:
    """``report.md``, ``index.html`` and ``results.tex`` in ``folder`` (figures already there)."""
    tables = [item for s in sections for item in s.items if isinstance(item, Table)]
    return [write_text(folder / "report.md", to_markdown(title, intro, sections)),
            write_text(folder / "index.html", to_html(title, intro, sections, folder)),
            write_text(folder / "results.tex", to_latex(tables, tex_preamble))]
