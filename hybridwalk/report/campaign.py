"""The campaign's figure: the certified fraction against each sampled value (stage 8).

Plain rows in (:meth:`hybridwalk.campaign.SampleResult.row`), PNG bytes out. One panel per sampled
column that varies (at most :data:`MAX_PANELS`, those with the widest spread of the fraction
first): the samples are put into :data:`BINS` equal-width bins of the column's range and each bin
shows the fraction of its samples whose per-mode theorems all hold, and, when walks were run, the
fraction whose walk passed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hybridwalk.walk.outputs import figure_bytes, plt

__all__ = ["certified_fraction_figure", "BINS", "MAX_PANELS"]

BINS = 5
MAX_PANELS = 12


def _binned(x: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    edges = np.linspace(x.min(), x.max(), BINS + 1)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, BINS - 1)
    count = np.bincount(idx, minlength=BINS)
    frac = np.where(count > 0, np.bincount(idx, weights=ok.astype(float), minlength=BINS) / np.maximum(count, 1), np.nan)
    return (edges[:-1] + edges[1:]) / 2, frac, count


def certified_fraction_figure(rows: list[dict[str, Any]], columns: list[str], title: str) -> bytes:
    """The figure (module docstring) for the sampled ``columns`` of ``rows``."""
    cert = np.array([bool(r["certified"]) for r in rows])
    walked = [r for r in rows if r.get("walk") not in (None, "not_run")]
    walk_ok = np.array([r.get("walk") == "numerical" for r in rows]) if walked else None
    panels = []
    for c in columns:
        x = np.array([float(r[c]) for r in rows])
        if not np.all(np.isfinite(x)) or x.max() <= x.min():
            continue
        centres, frac, count = _binned(x, cert)
        spread = np.nanmax(frac) - np.nanmin(frac)
        panels.append((-spread, c, x, centres, frac))
    panels = sorted(panels, key=lambda p: (p[0], p[1]))[:MAX_PANELS]
    n = max(len(panels), 1)
    cols = min(3, n)
    rows_n = math.ceil(n / cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(4 * cols, 2.6 * rows_n + 0.6), squeeze=False)
    for ax, (_, c, x, centres, frac) in zip(axes.flat, panels):
        width = (x.max() - x.min()) / BINS * 0.8
        ax.bar(centres, frac, width=width, color="#4c72b0", label="theorems hold (every mode)")
        if walk_ok is not None:
            _, wf, _ = _binned(x, walk_ok)
            ax.plot(centres, wf, "o-", color="#dd8452", label="walk passes")
        ax.set_ylim(0, 1.05)
        ax.set_title(c, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    if panels:
        axes.flat[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"{title}: certified fraction against each sampled value ({len(rows)} samples, {BINS} bins)",
                 fontsize=10)
    return figure_bytes(fig)
