"""The report's building blocks: a list of :class:`Block` rendered as Markdown or HTML, and
matplotlib figures saved as deterministic PNGs (fixed size and dpi, no timestamp)."""

from __future__ import annotations

import html
import io
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Block", "fmt", "pyplot", "save_png", "grouped_bars", "markdown", "html_page"]

_PNG = {"format": "png", "dpi": 110, "metadata": {"Software": None}}


@dataclass(frozen=True)
class Block:
    kind: str  # "h1", "h2", "h3", "p", "table", "figure", "code"
    content: Any


def fmt(x: Any, digits: int = 6) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def pyplot():
    """matplotlib.pyplot on the Agg backend, imported on first use: a command that only composes
    text (``hybridwalk certify`` prints its summary with this package's sentences) does not pay
    for matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, **_PNG)
    pyplot().close(fig)
    return buf.getvalue()


def grouped_bars(ax, labels: list[str], series: list[tuple[list[float], str]], ylabel: str, title: str,
                  *, fontsize: int = 8) -> None:
    """One group of bars per label, one bar per series (values, legend label), side by side."""
    x = np.arange(len(labels))
    width = 0.8 / len(series)
    for k, (values, label) in enumerate(series):
        ax.bar(x + (k - (len(series) - 1) / 2) * width, values, width, label=label)
    ax.set_xticks(x, labels, fontsize=fontsize)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)


def markdown(blocks: list[Block]) -> str:
    out = []
    for blk in blocks:
        if blk.kind in ("h1", "h2", "h3"):
            out.append("#" * int(blk.kind[1]) + " " + blk.content)
        elif blk.kind == "p":
            out.append(blk.content)
        elif blk.kind == "table":
            head, *rows = ([c.replace("|", "\\|") for c in r] for r in blk.content)  # a cell's | is not a column
            out.append("| " + " | ".join(head) + " |")
            out.append("|" + "---|" * len(head))
            out += ["| " + " | ".join(r) + " |" for r in rows]
        elif blk.kind == "figure":
            path, caption = blk.content
            out.append(f"![{caption}]({path})")
        out.append("")
    return "\n".join(out)


def html_page(blocks: list[Block], title: str) -> str:
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">', f"<title>{html.escape(title)}</title>",
           "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.45}"
           "table{border-collapse:collapse;font-size:0.9em}td,th{border:1px solid #bbb;padding:3px 7px}"
           "th{background:#eee}img{max-width:100%}</style></head><body>"]
    for blk in blocks:
        if blk.kind in ("h1", "h2", "h3"):
            out.append(f"<{blk.kind}>{html.escape(blk.content)}</{blk.kind}>")
        elif blk.kind == "p":
            out.append(f"<p>{html.escape(blk.content).replace('`', '')}</p>")
        elif blk.kind == "table":
            head, *rows = blk.content
            out.append("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>")
            out += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows]
            out.append("</table>")
        elif blk.kind == "figure":
            path, caption = blk.content
            out.append(f'<figure><img src="{html.escape(path)}" alt="{html.escape(caption)}">'
                       f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"
