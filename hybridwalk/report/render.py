"""certificate.json -> report.md, report.html and PNG figures (``hybridwalk report``).

The report is rendered from the certificate file alone (never from live objects), so anyone can
rebuild it. Both documents come from one list of blocks (headings, paragraphs, tables, figures);
figures are matplotlib PNGs written with fixed size, dpi and no timestamp, so regenerating gives
identical files.
"""

from __future__ import annotations

from typing import Callable

from hybridwalk.report.markup import Block, html_page, markdown
from hybridwalk.report.modes import gains_blocks, mode_blocks
from hybridwalk.report.physical import figure_walks, physical_blocks
from hybridwalk.report.robust import robust_blocks
from hybridwalk.report.switched import figure_switched, switched_blocks
from hybridwalk.report.tube import figure_funnel, tube_blocks
from hybridwalk.report.tube_gains import compared_blocks
from hybridwalk.report.walk import walk_blocks

__all__ = ["render_report"]

#: A re-checked tube.json record, a function returning one (or None), or None (no funnel); likewise
#: the funnels for each gain set (:func:`hybridwalk.report.tube_gains.compared_blocks`'s argument).
Tube = dict | Callable[[], dict | None] | None


def report_blocks(cert: dict, walk: dict | None = None, walk_dir: str = "walk",
                  physical: dict[str, tuple[dict, str]] | None = None,
                  robust: dict | None = None, tube: Tube = None,
                  voltage_limit: float | None = None, compared: Tube = None) -> tuple[list[Block], dict[str, bytes]]:
    """The report as blocks and figures: per mode, over the parameter box (``robust``, a re-checked
    robust.json record), switched (when the certificate has it), the funnel (``tube``, a
    re-checked tube.json record or a function returning one or None, called only when the
    sections before it are rendered: the caller's re-check of the funnel may run meanwhile), the
    funnel for each gain set (``compared``, likewise), the walk (when its summary is given), the walks on physical plants (``physical``: folder name ->
    (summary, folder relative to the report)), gains and assumptions."""
    b, figs = mode_blocks(cert)
    if robust is not None:
        b += robust_blocks(robust)
    if "switched" in cert:
        figs["switched.png"] = figure_switched(cert)
        b += switched_blocks(cert)
    if callable(tube):
        tube = tube()
    if tube is not None:
        if tube["verdict"] == "certified":
            figs["funnel.png"] = figure_funnel(tube)
        b += tube_blocks(tube, voltage_limit)
    if callable(compared):
        compared = compared()
    if compared is not None:
        b += ([] if tube is not None else [Block("h2", "Funnels along a stretch of the walk")]) + \
            compared_blocks(compared, voltage_limit)
    if walk is not None:
        b += walk_blocks(walk, walk_dir)
    if physical:
        figs["walks.png"] = figure_walks(physical, walk)
        b += physical_blocks(physical, walk)
    b += gains_blocks(cert)
    return b, figs


def render_report(cert: dict, *, walk: dict | None = None, walk_dir: str = "walk",
                  physical: dict[str, tuple[dict, str]] | None = None, robust: dict | None = None,
                  tube: Tube = None, voltage_limit: float | None = None, compared: Tube = None) -> dict[str, bytes]:
    """report.md, report.html and the figures, as file name -> bytes (the walk's figures are
    referenced from ``walk_dir``, relative to the report, when a walk summary is given; likewise
    each physical walk's from its folder)."""
    blocks, figs = report_blocks(cert, walk, walk_dir, physical, robust, tube, voltage_limit, compared)
    files = dict(figs)
    files["report.md"] = markdown(blocks).encode()
    files["report.html"] = html_page(blocks, f"hybridwalk certificate: {cert['model']['name']}").encode()
    return files
