"""Markdown and HTML reports of designs (and of ``robustpi reproduce``).

A report is a list of :class:`Section`; each sets what the paper shows (its
figure caption, its setting and its stated figures) beside what the toolbox
produced (its PNG figures), followed by the table of paper-versus-toolbox
comparisons with pass/fail marks and the full text of the design checks.
The Markdown report links the PNGs by relative path; the HTML report embeds
them (base64), so it is one self-contained file.
"""

from __future__ import annotations

import base64
import html
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._files import write_text
from .comparison import PaperComparison

__all__ = ["PAPER_CAPTIONS", "Section", "paper_caption", "write_report"]

PAPER_CAPTIONS: dict[int, str] = {
    1: "Close-loop response of the uncertain first-order system.",
    2: "Close-loop response of the uncertain inverted pendulum attached to a DC-motor.",
}
"""The captions of the paper's figures, as printed (the figures themselves are
not in the text the toolbox was built from)."""

_PASS_MD, _FAIL_MD = "PASS", "**FAIL**"
_PASS_HTML = '<span style="color:green">&#10004; pass</span>'
_FAIL_HTML = '<span style="color:red">&#10008; fail</span>'


@dataclass
class Section:
    """One part of a report: an example reproduction or a design.

    Parameters
    ----------
    title : str
        Heading.
    paper : str
        What the paper shows or states (caption, setting); Markdown-free text.
    figures : list of Path
        The toolbox's PNG figures.
    comparisons : list of PaperComparison
        Paper-versus-toolbox figures with pass/fail.
    details : str
        Plain text (design checks, notes), shown preformatted.
    details_html : str, optional
        An HTML rendering of the details (e.g. ``Report._repr_html_()``);
        used by the HTML report instead of ``details``.
    error : str, optional
        Set when the section could not be produced; the section then fails.
    files : list of Path
        Other files the part wrote (tables, data), linked from the report.

    Raises
    ------
    TypeError
        When ``title`` is missing (the fields are stored as given).

    Examples
    --------
    >>> from robustpi.records import PaperComparison, Section
    >>> ok = PaperComparison.close("y_bar", "0.01", 0.01, 0.0101, 0.05)
    >>> sec = Section("Example 1", comparisons=[ok])
    >>> sec.passed
    True
    """

    title: str
    paper: str = ""
    figures: list[Path] = field(default_factory=list)
    comparisons: list[PaperComparison] = field(default_factory=list)
    details: str = ""
    details_html: str = ""
    error: str | None = None
    files: list[Path] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """True when there is no error and every comparison passes."""
        return self.error is None and all(c.passed for c in self.comparisons)


def paper_caption(*texts: str) -> str:
    """The paper's caption for the first ``Figure N`` named in ``texts``, or "".

    Parameters
    ----------
    *texts : str
        Texts to search (a title, a docstring), in order; None or "" are skipped.

    Returns
    -------
    str
        ``'Figure N of the paper: "<caption>"'`` for the first figure of
        ``PAPER_CAPTIONS`` named, else "".

    Raises
    ------
    TypeError
        If a text is neither a string nor None.

    Examples
    --------
    >>> from robustpi.records import paper_caption
    >>> paper_caption("Example 1 (Figure 1)")
    'Figure 1 of the paper: "Close-loop response of the uncertain first-order system."'
    >>> paper_caption("no figure here")
    ''
    """
    for text in texts:
        match = re.search(r"Figure\s+(\d+)", text or "")
        if match and int(match.group(1)) in PAPER_CAPTIONS:
            n = int(match.group(1))
            return f"Figure {n} of the paper: \"{PAPER_CAPTIONS[n]}\""
    return ""


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _md_cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _relative(path: Path, start: Path) -> str:
    try:
        return Path(os.path.relpath(Path(path).resolve(), start.resolve())).as_posix()
    except ValueError:  # another drive on Windows
        return Path(path).resolve().as_posix()


def render_markdown(title: str, sections: Sequence[Section], base: Path,
                    source: str = "the paper") -> str:
    """The report as Markdown; figure links are relative to ``base``.

    ``source`` names what the toolbox is set beside: the paper, or a spec.
    """
    ok = all(s.passed for s in sections)
    out = [f"# {title}", "", f"Overall: {_PASS_MD if ok else _FAIL_MD}", ""]
    out += ["| part | result |", "|---|---|"]
    out += [f"| {_md_cell(s.title)} | {_PASS_MD if s.passed else _FAIL_MD} |" for s in sections]
    for s in sections:
        out += ["", f"## {s.title}", ""]
        if s.error:
            out += [f"**Error:** {_md_cell(s.error)}", ""]
        figs = " ".join(f"![{p.name}]({_relative(p, base)})" for p in s.figures) or "(none)"
        out += [f"| {source} | the toolbox |", "|---|---|", f"| {_md_cell(s.paper)} | {figs} |"]
        if s.comparisons:
            short = source.removeprefix("the ")
            out += ["", f"| quantity | {short} | toolbox | criterion | result |",
                    "|---|---|---|---|---|"]
            for c in s.comparisons:
                out.append(
                    f"| {_md_cell(c.quantity)} | {_md_cell(c.paper)} | "
                    f"{_md_cell(_value(c.value))} | {_md_cell(c.criterion)} | "
                    f"{_PASS_MD if c.passed else _FAIL_MD} |"
                )
        if s.files:
            out += ["", "Files: " + ", ".join(f"[{p.name}]({_relative(p, base)})"
                                             for p in s.files)]
        if s.details:
            out += ["", "```text", s.details.rstrip(), "```"]
    return "\n".join(out) + "\n"


def _img(path: Path) -> str:
    try:
        data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    except OSError:
        return f"<p>missing figure {html.escape(str(path))}</p>"
    return (
        f'<figure><img alt="{html.escape(Path(path).name)}" style="max-width:100%" '
        f'src="data:image/png;base64,{data}"><figcaption>{html.escape(Path(path).name)}'
        "</figcaption></figure>"
    )


_STYLE = """
body { font-family: sans-serif; max-width: 80em; margin: auto; padding: 1em; }
table { border-collapse: collapse; margin: 0.5em 0; }
td, th { border: 1px solid #ccc; padding: 0.25em 0.6em; vertical-align: top; text-align: left; }
td.paper { width: 30%; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; }
"""


def render_html(title: str, sections: Sequence[Section], base: Path | None = None,
                source: str = "the paper") -> str:
    """The report as one HTML page: figures embedded, other files linked from ``base``."""
    esc = html.escape
    ok = all(s.passed for s in sections)
    out = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{esc(title)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{esc(title)}</h1>",
        f"<p>Overall: {_PASS_HTML if ok else _FAIL_HTML}</p>",
        "<table><tr><th>part</th><th>result</th></tr>",
    ]
    out += [
        f"<tr><td>{esc(s.title)}</td><td>{_PASS_HTML if s.passed else _FAIL_HTML}</td></tr>"
        for s in sections
    ]
    out.append("</table>")
    for s in sections:
        out.append(f"<h2>{esc(s.title)}</h2>")
        if s.error:
            out.append(f'<p style="color:red"><b>Error:</b> {esc(s.error)}</p>')
        figs = "".join(_img(p) for p in s.figures) or "(none)"
        out.append(
            f"<table><tr><th>{esc(source)}</th><th>the toolbox</th></tr>"
            f'<tr><td class="paper">{esc(s.paper)}</td><td>{figs}</td></tr></table>'
        )
        if s.comparisons:
            out.append(
                f"<table><tr><th>quantity</th><th>{esc(source.removeprefix('the '))}</th>"
                "<th>toolbox</th>"
                "<th>criterion</th><th>result</th></tr>"
            )
            for c in s.comparisons:
                out.append(
                    f"<tr><td>{esc(c.quantity)}</td><td>{esc(c.paper)}</td>"
                    f"<td>{esc(_value(c.value))}</td><td>{esc(c.criterion)}</td>"
                    f"<td>{_PASS_HTML if c.passed else _FAIL_HTML}</td></tr>"
                )
            out.append("</table>")
        if s.files:
            links = ", ".join(
                f'<a href="{esc(_relative(p, base) if base else Path(p).as_posix())}">'
                f"{esc(Path(p).name)}</a>" for p in s.files
            )
            out.append(f"<p>Files: {links}</p>")
        if s.details_html:
            out.append(s.details_html)
        elif s.details:
            out.append(f"<pre>{esc(s.details.rstrip())}</pre>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_report(
    title: str, sections: Sequence[Section], out_dir: Path | str, stem: str = "report",
    source: str = "the paper",
) -> tuple[Path, Path]:
    """Write ``<stem>.md`` and ``<stem>.html`` into ``out_dir``.

    Parameters
    ----------
    title : str
        The report's title.
    sections : sequence of Section
        Its parts, in order.
    out_dir : path
        The folder, created if needed; the Markdown links figures relative to it.
    stem : str, default "report"
        The file names' stem.
    source : str, default "the paper"
        Heads the column the toolbox's figures are set beside (``"the paper"``
        for reproductions, ``"the spec"`` for designs).

    Returns
    -------
    (Path, Path)
        The Markdown and HTML files.

    Raises
    ------
    OSError
        If the folder or the files cannot be written.

    Examples
    --------
    >>> import tempfile
    >>> from robustpi.records import Section, write_report
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     md, page = write_report("Demo", [Section("One part", details="ok")], tmp)
    ...     md.name, page.name, "One part" in md.read_text()
    ('report.md', 'report.html', True)
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = out / f"{stem}.md"
    page = out / f"{stem}.html"
    # atomically (robustpi._files): an interrupted run never leaves half a report
    write_text(md, render_markdown(title, sections, out, source))
    write_text(page, render_html(title, sections, out, source))
    return md, page
