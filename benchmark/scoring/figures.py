"""Figures for per-model scores: reliability diagrams (paper Fig. 16) and
confusion matrices (Figs. 14–15).  Every figure is saved as PNG and SVG,
atomically, with the matplotlib Agg backend (no display needed)."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, cast

import numpy as np

from spbench.io import write_with
from spbench.scoring.metrics import Reliability

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Titles of the calibrators in figures and reports (one spelling everywhere): the CLI's name
#: (``--calibrators``) first, then the paper's abbreviation, which the reports otherwise never define.
CALIBRATOR_TITLES = {
    "raw": "raw, no calibration",
    "temperature": "temperature (TS)",
    "dirichlet": "dirichlet (DC)",
    "density_aware": "density_aware (DAC)",
}


def pyplot() -> ModuleType:
    """matplotlib.pyplot with the Agg backend (imported on first use), or the caller's own backend
    where the caller already imported pyplot."""
    import matplotlib  # lazy: the figures extra; scoring must not need it

    if "matplotlib.pyplot" not in sys.modules:
        # nobody chose a backend: draw off-screen.  A caller already using pyplot (a notebook's inline
        # backend, a script's windows) keeps theirs: switching would close their open figures and stop a
        # notebook from showing its plots; the files are saved the same with any backend.
        matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt  # lazy: after the backend is chosen

    return plt


def save_figure(fig: Figure, stem: str | Path, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Save ``fig`` as ``stem.png`` and ``stem.svg`` atomically, then close it.

    The figures here are laid out with ``tight_layout`` when built, so they are
    saved at their own size with that layout frozen: ``bbox_inches="tight"``,
    or a layout engine left on the figure, makes ``savefig`` draw every figure
    twice per format (measured: half of the figures' time).
    """
    plt = pyplot()
    fig.set_layout_engine(None)  # positions stay as tight_layout left them
    paths = []
    for fmt in formats:
        target = Path(f"{stem}.{fmt}")

        def save(tmp: Path, fmt: str = fmt) -> None:
            fig.savefig(tmp, format=fmt, dpi=150)

        paths.append(write_with(target, save))
    plt.close(fig)
    return paths


def reliability_diagram(table: Reliability, *, title: str, ece: float, ax: Axes | None = None) -> Figure | None:
    """Bars of accuracy per confidence bin against the diagonal, with bin counts; the new figure, or None
    when drawn on the caller's ``ax``."""
    plt = pyplot()
    fig: Figure | None = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(4.2, 4.2))
    width = table.upper - table.lower
    centres = (table.lower + table.upper) / 2
    acc = np.nan_to_num(table.accuracy, nan=0.0)
    conf = np.nan_to_num(table.mean_confidence, nan=0.0)
    ax.bar(centres, acc, width=width, edgecolor="black", color="#4C72B0", label="accuracy")
    gap_bottom = np.minimum(acc, conf)
    ax.bar(
        centres,
        np.abs(conf - acc),
        bottom=gap_bottom,
        width=width,
        color="#DD8452",
        alpha=0.45,
        edgecolor="#DD8452",
        hatch="//",
        label="gap to confidence",
    )
    ax.plot([0, 1], [0, 1], "k--", linewidth=1, label="perfect calibration")
    for c, a, n in zip(centres, acc, table.count):
        if n:
            ax.text(c, min(a + 0.02, 0.97), str(int(n)), ha="center", va="bottom", fontsize=6)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("confidence S(x) (max probability)")
    ax.set_ylabel("accuracy (fraction correct)")
    ece_text = "n/a" if not np.isfinite(ece) else f"{ece:.3f}"
    ax.set_title(f"{title}\nECE = {ece_text}", fontsize=9)
    ax.legend(loc="upper left", fontsize=6)
    return fig


def reliability_grid(tables: dict[str, tuple[Reliability, float]], *, side: str) -> Figure:
    """One panel per calibrator ('raw' first), as the paper's Fig. 16."""
    plt = pyplot()
    n = len(tables)
    fig, axes = plt.subplots(1, n, figsize=(4.0 * n, 4.3), squeeze=False)
    for ax, (name, (table, ece)) in zip(axes[0], tables.items()):
        reliability_diagram(table, title=f"{CALIBRATOR_TITLES.get(name, name)} ({side})", ece=ece, ax=ax)
    fig.tight_layout()
    return cast("Figure", fig)  # pyplot() is a module: its functions are untyped here


def confusion_figure(matrix: np.ndarray, names: Sequence[str], *, title: str) -> Figure:
    """Row-normalised confusion matrix (true class rows, predicted columns) with counts."""
    plt = pyplot()
    k = len(names)
    support = matrix.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(support > 0, matrix / np.maximum(support, 1), np.nan)
    fig, ax = plt.subplots(figsize=(0.5 * k + 3, 0.5 * k + 2.5))
    image = ax.imshow(share, vmin=0, vmax=1, cmap="Blues")
    for i in range(k):
        for j in range(k):
            if matrix[i, j]:
                ax.text(
                    j,
                    i,
                    str(int(matrix[i, j])),
                    ha="center",
                    va="center",
                    fontsize=6,
                    color="white" if share[i, j] > 0.6 else "black",
                )
    ax.set_xticks(range(k), names, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(k), names, fontsize=7)
    ax.set_xlabel("predicted grasp type")
    ax.set_ylabel("true grasp type")
    ax.set_title(title, fontsize=9)
    fig.colorbar(image, ax=ax, fraction=0.046, label="share of true class")
    fig.tight_layout()
    return cast("Figure", fig)  # pyplot() is a module: its functions are untyped here
