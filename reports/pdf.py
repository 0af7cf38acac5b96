"""PDF layout: reportlab platypus for text, tables, contents and bookmarks; matplotlib vector figures.

reportlab lays out the document (paragraph flow, real tables, a table of contents, PDF
outline entries). reportlab cannot draw a PDF inside a PDF, so each matplotlib figure is saved
by matplotlib's own PDF backend (vector paths, embedded TrueType text) and a
:class:`VectorFigure` flowable only reserves its box and records where on which page it was
placed; after the layout, :func:`finish` stamps each figure's page onto the report page at that
spot with pypdf (``merge_transformed_page``: the figure becomes a form XObject, still vector).
The result is written atomically.

Text uses the DejaVu Sans family shipped with matplotlib (so ‖r‖, Λ, κ, Z̃, µs, − render, and
the figures and the text share one typeface).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
import numpy as np
from pypdf import PdfReader, PdfWriter, Transformation
from reportlab.lib import colors
from reportlab.lib.enums import TA_CENTER
from reportlab.lib.pagesizes import A4
from reportlab.lib.styles import ParagraphStyle
from reportlab.lib.units import cm
from reportlab.pdfbase import pdfmetrics
from reportlab.pdfbase.ttfonts import TTFont
from reportlab.platypus import (
    BaseDocTemplate, Flowable, Frame, KeepTogether, PageTemplate, Paragraph, Spacer, Table, TableStyle,
)
from reportlab.platypus.tableofcontents import TableOfContents

from ospnn.core.cache import write_atomic

PAGE = A4
MARGIN = 2.0 * cm
TEXT_WIDTH = PAGE[0] - 2 * MARGIN
FONT = "DejaVuSans"
FONT_BOLD = "DejaVuSans-Bold"
FONT_MONO = "DejaVuSansMono"
FIGURE_WIDTH_IN = 6.5  # matplotlib figure width (in): close to TEXT_WIDTH, so fonts print 1:1

_fonts_registered = False


def register_fonts() -> None:
    """Register the DejaVu family from matplotlib's data folder with reportlab (once)."""
    global _fonts_registered
    if _fonts_registered:
        return
    ttf = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
    faces = {
        FONT: "DejaVuSans.ttf",
        FONT_BOLD: "DejaVuSans-Bold.ttf",
        "DejaVuSans-Oblique": "DejaVuSans-Oblique.ttf",
        "DejaVuSans-BoldOblique": "DejaVuSans-BoldOblique.ttf",
        FONT_MONO: "DejaVuSansMono.ttf",
    }
    for name, file in faces.items():
        pdfmetrics.registerFont(TTFont(name, str(ttf / file)))
    pdfmetrics.registerFontFamily(FONT, normal=FONT, bold=FONT_BOLD, italic="DejaVuSans-Oblique",
                                  boldItalic="DejaVuSans-BoldOblique")
    _fonts_registered = True


def styles() -> dict[str, ParagraphStyle]:
    register_fonts()
    base = ParagraphStyle("body", fontName=FONT, fontSize=9.5, leading=13, spaceAfter=5)
    return {
        "body": base,
        "small": ParagraphStyle("small", parent=base, fontSize=8, leading=10.5),
        "caption": ParagraphStyle("caption", parent=base, fontSize=8.5, leading=11, spaceBefore=3,
                                  spaceAfter=10, textColor=colors.HexColor("#333333")),
        "title": ParagraphStyle("title", parent=base, fontName=FONT_BOLD, fontSize=15, leading=19,
                                alignment=TA_CENTER, spaceAfter=4),
        "subtitle": ParagraphStyle("subtitle", parent=base, fontSize=9, leading=12, alignment=TA_CENTER,
                                   spaceAfter=6),
        "H1": ParagraphStyle("H1", parent=base, fontName=FONT_BOLD, fontSize=14, leading=18,
                             spaceBefore=12, spaceAfter=6, keepWithNext=1),
        "contents": ParagraphStyle("contents", parent=base, fontName=FONT_BOLD, fontSize=11, leading=14,
                                   spaceBefore=9, spaceAfter=4),
        "H2": ParagraphStyle("H2", parent=base, fontName=FONT_BOLD, fontSize=11, leading=14,
                             spaceBefore=9, spaceAfter=4, keepWithNext=1),
        "H2A": ParagraphStyle("H2A", parent=base, fontName=FONT_BOLD, fontSize=11, leading=14,
                              spaceBefore=9, spaceAfter=4, keepWithNext=1),
        "H3": ParagraphStyle("H3", parent=base, fontName=FONT_BOLD, fontSize=9.5, leading=12,
                             spaceBefore=6, spaceAfter=3, keepWithNext=1),
        "answer": ParagraphStyle("answer", parent=base, fontSize=9.5, leading=13, leftIndent=6,
                                 borderColor=colors.HexColor("#3b6ea5"), borderWidth=0, borderPadding=(3, 4, 3, 6),
                                 backColor=colors.HexColor("#eef3f9"), spaceBefore=2, spaceAfter=8),
        "notice": ParagraphStyle("notice", parent=base, backColor=colors.HexColor("#fff4e0"),
                                 borderColor=colors.HexColor("#e0a040"), borderWidth=0.6,
                                 borderPadding=5, spaceBefore=6, spaceAfter=10),
        "bullet": ParagraphStyle("bullet", parent=base, leftIndent=12, bulletIndent=2, bulletFontName=FONT),
        "cell": ParagraphStyle("cell", parent=base, fontSize=8, leading=10, spaceAfter=0),
        "cellbold": ParagraphStyle("cellbold", parent=base, fontName=FONT_BOLD, fontSize=8, leading=10,
                                   spaceAfter=0),
    }


# ----------------------------------------------------------------------------- tables


def table(header_rows: list[list], rows: list[list], *, col_widths=None, spans=(), numeric_from: int = 1,
          highlight: list[tuple[int, int]] = (), font_size: float = 8.0, wrap_text: bool = False) -> Table:
    """A real table: bold header rows, grid, numbers right-aligned from column ``numeric_from``.

    ``spans`` are reportlab SPAN commands' (start, end) cell pairs; ``highlight`` lists body
    cells (column, row) to print bold (e.g. the best value of a row). With ``wrap_text`` string
    cells become paragraphs (long keys and values wrap instead of overflowing).
    """
    st = styles()
    body = [list(r) for r in rows]
    h = len(header_rows)
    if col_widths is None:
        col_widths = _auto_widths(header_rows, body, font_size)
    if wrap_text:
        body = [[Paragraph(_escape(c), st["cell"]) if isinstance(c, str) else c for c in r] for r in body]
    head_style = ParagraphStyle("head", parent=st["cellbold"], fontSize=font_size, leading=font_size + 2,
                                alignment=TA_CENTER)
    header = [[Paragraph(_escape(c), head_style) if isinstance(c, str) and c else c for c in r] for r in header_rows]
    data = header + body
    commands = [
        ("FONTNAME", (0, 0), (-1, -1), FONT),
        ("FONTSIZE", (0, 0), (-1, -1), font_size),
        ("LEADING", (0, 0), (-1, -1), font_size + 2),
        ("FONTNAME", (0, 0), (-1, h - 1), FONT_BOLD),
        ("BACKGROUND", (0, 0), (-1, h - 1), colors.HexColor("#dde6f0")),
        ("GRID", (0, 0), (-1, -1), 0.4, colors.HexColor("#8a9bb0")),
        ("VALIGN", (0, 0), (-1, -1), "MIDDLE"),
        ("ALIGN", (0, 0), (-1, h - 1), "CENTER"),
        ("ALIGN", (numeric_from, h), (-1, -1), "RIGHT"),
        ("TOPPADDING", (0, 0), (-1, -1), 2),
        ("BOTTOMPADDING", (0, 0), (-1, -1), 2),
    ]
    for i in range(h, len(data)):
        if (i - h) % 2 == 1:
            commands.append(("BACKGROUND", (0, i), (-1, i), colors.HexColor("#f4f6f9")))
    for start, end in spans:
        commands.append(("SPAN", start, end))
    for col, row in highlight:
        commands.append(("FONTNAME", (col, row + h), (col, row + h), FONT_BOLD))
    t = Table(data, colWidths=col_widths, repeatRows=h, hAlign="LEFT")
    t.setStyle(TableStyle(commands))
    return t


def _auto_widths(header_rows, body, font_size: float) -> list[float]:
    """Column widths: body text unbroken; headers on one line when the page allows, else wrapped at words."""
    pad = 13.0  # the cell's left and right padding plus a little air
    n = max(len(r) for r in list(header_rows) + body)
    body_w = [0.0] * n
    word_w = [0.0] * n
    full_w = [0.0] * n
    for r in body:
        for i, c in enumerate(r):
            if isinstance(c, str):
                body_w[i] = max(body_w[i], pdfmetrics.stringWidth(c, FONT, font_size))
    spanned = len(header_rows) > 1  # a spanning first header row: its texts do not size single columns
    for k, r in enumerate(header_rows):
        for i, c in enumerate(r):
            if isinstance(c, str) and c and not (spanned and k == 0 and i > 0):
                word_w[i] = max(word_w[i], max(pdfmetrics.stringWidth(w, FONT_BOLD, font_size) for w in c.split()))
                full_w[i] = max(full_w[i], pdfmetrics.stringWidth(c, FONT_BOLD, font_size))
    low = [max(b, w) + pad for b, w in zip(body_w, word_w)]
    high = [max(b, f) + pad for b, f in zip(body_w, full_w)]
    if sum(high) <= TEXT_WIDTH:
        return high
    if sum(low) <= TEXT_WIDTH:
        f = (TEXT_WIDTH - sum(low)) / (sum(high) - sum(low))
        return [lo + f * (hi - lo) for lo, hi in zip(low, high)]
    return [w * TEXT_WIDTH / sum(low) for w in low]


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def para(text: str, style: str = "body") -> Paragraph:
    """A paragraph of reportlab mini-markup (<b>, <i>, <sub>, <super>, <font>)."""
    return Paragraph(text, styles()[style])


def plain(text: str, style: str = "body") -> Paragraph:
    """A paragraph of literal text (no markup)."""
    return Paragraph(_escape(text), styles()[style])


def bullet(text: str) -> Paragraph:
    """A bullet point of literal text."""
    return Paragraph(_escape(text), styles()["bullet"], bulletText="•")


def not_available(reason: str) -> Paragraph:
    """The plain statement a section prints when its input is missing."""
    return Paragraph(f"<b>Not available:</b> {_escape(reason)}", styles()["notice"])


# ----------------------------------------------------------------------------- figures


@dataclass
class Placement:
    page: int
    x: float
    y: float
    width: float
    height: float


@dataclass
class FigureStore:
    """matplotlib figures rendered to vector PDF, and where the layout put each one."""

    pdfs: dict[str, bytes] = field(default_factory=dict)
    placements: dict[str, Placement] = field(default_factory=dict)

    def add(self, key: str, fig) -> bytes:
        """Render ``fig`` (a :class:`matplotlib.figure.Figure`) to vector PDF under ``key``."""
        # TrueType text (type 42) stays selectable; the typeface is the text's
        with matplotlib.rc_context({"pdf.fonttype": 42, "font.family": "DejaVu Sans"}):
            buf = io.BytesIO()
            fig.savefig(buf, format="pdf")
        self.pdfs[key] = buf.getvalue()
        return self.pdfs[key]


class VectorFigure(Flowable):
    """Reserves the box of a vector figure; records its page and absolute position when drawn."""

    def __init__(self, store: FigureStore, key: str, width: float = TEXT_WIDTH, max_height: float | None = None):
        super().__init__()
        self.store, self.key = store, key
        box = PdfReader(io.BytesIO(store.pdfs[key])).pages[0].mediabox
        self.src_w, self.src_h = float(box.width), float(box.height)
        self.width = min(width, self.src_w * 1.25)
        self.height = self.width * self.src_h / self.src_w
        if max_height is not None and self.height > max_height:
            self.height = max_height
            self.width = self.height * self.src_w / self.src_h

    def wrap(self, avail_width, avail_height):
        if self.width > avail_width:
            self.height *= avail_width / self.width
            self.width = avail_width
        return self.width, self.height

    def draw(self):
        # every layout pass overwrites the entry, so the final pass's position wins
        x, y = self.canv.absolutePosition(0, 0)
        self.store.placements[self.key] = Placement(self.canv.getPageNumber(), x, y, self.width, self.height)


def figure_block(store: FigureStore, key: str, fig, caption: str, *, max_height: float | None = None,
                 heading: Paragraph | None = None) -> KeepTogether:
    """Figure plus caption (and an optional heading before it), kept on one page."""
    store.add(key, fig)
    limit = max_height if max_height is not None else PAGE[1] - 2 * MARGIN - 80
    parts = [VectorFigure(store, key, max_height=limit), para(caption, "caption")]
    return KeepTogether(([heading] if heading is not None else []) + parts)


# ----------------------------------------------------------------------------- document


class ReportDoc(BaseDocTemplate):
    """Headings (styles H1, H2) become table-of-contents entries and PDF outline entries."""

    def __init__(self, target, *, title: str, footer: str, **kw):
        super().__init__(target, pagesize=PAGE, leftMargin=MARGIN, rightMargin=MARGIN, topMargin=MARGIN,
                         bottomMargin=MARGIN, title=title, author="ospnn", subject=footer, **kw)
        self.footer = footer
        frame = Frame(MARGIN, MARGIN, TEXT_WIDTH, PAGE[1] - 2 * MARGIN, id="body")
        self.addPageTemplates([PageTemplate("page", [frame], onPage=self._decorate)])
        self._heading_count = 0

    def _decorate(self, canv, doc):
        canv.saveState()
        canv.setFont(FONT, 7.5)
        canv.setFillColor(colors.HexColor("#555555"))
        canv.drawString(MARGIN, MARGIN * 0.55, self.footer)
        canv.drawRightString(PAGE[0] - MARGIN, MARGIN * 0.55, f"page {doc.page}")
        canv.restoreState()

    def beforeDocument(self):
        self._heading_count = 0

    def afterFlowable(self, flowable):
        # H2A: a subsection in the PDF outline but not in the printed contents (the appendix's)
        if isinstance(flowable, Paragraph) and flowable.style.name in ("H1", "H2", "H2A"):
            level = 0 if flowable.style.name == "H1" else 1
            text = flowable.getPlainText()
            self._heading_count += 1
            key = f"h{self._heading_count}"
            self.canv.bookmarkPage(key)
            self.canv.addOutlineEntry(text, key, level=level, closed=flowable.style.name == "H2A")
            if flowable.style.name != "H2A":
                self.notify("TOCEntry", (level, text, self.page, key))


def contents() -> TableOfContents:
    toc = TableOfContents()
    toc.levelStyles = [
        ParagraphStyle("toc0", fontName=FONT_BOLD, fontSize=10, leading=14, leftIndent=0),
        ParagraphStyle("toc1", fontName=FONT, fontSize=9, leading=12, leftIndent=14),
    ]
    toc.dotsMinLevel = 0
    return toc


def render(story: list, out_pdf: Path, store: FigureStore, *, title: str, footer: str) -> Path:
    """Lay out ``story``, stamp the vector figures in place, write ``out_pdf`` atomically."""
    register_fonts()
    buf = io.BytesIO()
    doc = ReportDoc(buf, title=title, footer=footer)
    doc.multiBuild(story)
    writer = PdfWriter(clone_from=PdfReader(io.BytesIO(buf.getvalue())))
    missing = sorted(set(store.pdfs) - set(store.placements))
    if missing:
        raise RuntimeError(f"figures not placed by the layout: {missing}")  # a bug in the report code
    for key, where in store.placements.items():
        page = PdfReader(io.BytesIO(store.pdfs[key])).pages[0]
        scale = where.width / float(page.mediabox.width)
        transform = Transformation().translate(-float(page.mediabox.left), -float(page.mediabox.bottom))
        transform = transform.scale(scale).translate(where.x, where.y)
        writer.pages[where.page - 1].merge_transformed_page(page, transform)
    writer.page_mode = "/UseOutlines"
    writer.add_metadata({"/Title": title, "/Author": "ospnn", "/Subject": footer})
    out = io.BytesIO()
    writer.write(out)
    write_atomic(Path(out_pdf), out.getvalue())
    return Path(out_pdf)


def spacer(h: float = 6) -> Spacer:
    return Spacer(1, h)


def num(v, sig: int = 3) -> str:
    """A number to ``sig`` significant figures (fixed notation from 1e-3 to 1e6, else scientific)."""
    if v is None:
        return "–"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    v = float(v)
    if not math.isfinite(v):
        return "∞" if v > 0 else ("−∞" if v < 0 else "–")
    if v == 0:
        return "0"
    if 1e-3 <= abs(v) < 1e6:
        digits = max(sig - 1 - int(math.floor(math.log10(abs(v)))), 0)
        return f"{round(v, digits):.{digits}f}"
    return f"{v:.{sig - 1}e}"
