"""``written.png``: what the pen wrote, as a reader facing the board sees it (board coordinate
``a`` points to the robot's left, so it is drawn negated), in mm.

Three views of the same samples (the twin's pen tip while writing, on the true board, against
the glyphs as fitted: :func:`~h2bis.report.figures.writing_errors`): the message at
true scale with the trace coloured by its deviation from the glyph; the deviation magnified (each
sample drawn at its nearest glyph point plus ``k`` times its deviation); a true-scale close-up
around the largest deviation. Each carries a scale bar.
"""

from __future__ import annotations

import matplotlib
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar
import numpy as np

from codels.supervisor.mission.automaton import Mission
from codels.supervisor.schemes import Board
from h2bis.report.figures import WritingErrors, intervals, writing_errors
from h2bis.report.session import Session

__all__ = ["written_figure", "magnification", "DEVIATION_LABEL"]

MM = 1e3
DEVIATION_LABEL = "pen tip's deviation from its glyph (mm)"
CMAP = "viridis"
MAGNIFIED_MAX_MM = 5.0
"""The magnified view shows the largest deviation about this large."""


def magnification(max_deviation_mm: float) -> int:
    """The largest of 1, 2, 5, 10, 20, 50... that draws ``max_deviation_mm`` at most
    :data:`MAGNIFIED_MAX_MM` (1 for no deviation)."""
    if max_deviation_mm <= 0:
        return 1
    best = 1
    for decade in (1, 10, 100, 1000, 10000):
        for step in (1, 2, 5):
            if step * decade * max_deviation_mm <= MAGNIFIED_MAX_MM:
                best = step * decade
    return best


def _as_read(ab_m: np.ndarray) -> np.ndarray:
    """Board coordinates (m) as drawn: mm, ``a`` negated."""
    return np.column_stack((-MM * ab_m[:, 0], MM * ab_m[:, 1])) if len(ab_m) else np.zeros((0, 2))


def _coloured_trace(ax: Axes, xy: np.ndarray, strokes: np.ndarray, deviation_mm: np.ndarray, norm: Normalize,
                    width: float) -> LineCollection:
    """The trace, stroke by stroke (no segment between strokes), each segment coloured by the
    mean deviation of its ends."""
    segments, values = [], []
    for k in sorted(set(strokes.tolist())):
        idx = np.flatnonzero(strokes == k)
        segments.extend(np.stack((xy[idx[:-1]], xy[idx[1:]]), axis=1))
        values.extend((deviation_mm[idx[:-1]] + deviation_mm[idx[1:]]) / 2)
    lines = LineCollection(segments, cmap=CMAP, norm=norm, linewidths=width, capstyle="round")
    lines.set_array(np.asarray(values))
    ax.add_collection(lines)
    return lines


def _glyph_lines(ax: Axes, glyphs: list[np.ndarray], band: bool) -> None:
    for i, g in enumerate(glyphs):
        xy = _as_read(g)
        if band:
            ax.plot(xy[:, 0], xy[:, 1], color="0.88", lw=8, solid_capstyle="round", zorder=0,
                    label="glyphs (Hershey futural), as fitted" if i == 0 else None)
        ax.plot(xy[:, 0], xy[:, 1], color="0.35", lw=0.6, zorder=1, label="glyph centre line" if i == 0 else None)


def _scale_bar(ax: Axes, length_mm: float, text: str, loc: str = "lower right") -> None:
    ax.add_artist(AnchoredSizeBar(ax.transData, length_mm, text, loc, pad=0.4, borderpad=0.6, sep=3, frameon=True,
                                  size_vertical=0, fontproperties={"size": 8}))


def written_figure(s: Session, mission: Mission, board: Board, summary: dict,
                   errors: WritingErrors | None = None) -> Figure:
    """``written.png``; ``s`` has mission states; ``errors``: :func:`writing_errors`'s, if the
    caller has them."""
    e = errors if errors is not None else writing_errors(s, mission, board, float(summary["f_star_n"]))
    deviation_mm = MM * e.path_error_m
    norm = Normalize(0.0, max(float(np.max(deviation_mm, initial=0.0)), 1e-6))
    fig = Figure(figsize=(12, 8.6))
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 2, height_ratios=(1.25, 1), width_ratios=(2.1, 1), hspace=0.32, wspace=0.12, top=0.91)
    main = fig.add_subplot(grid[0, :])
    magnified = fig.add_subplot(grid[1, 0])
    close = fig.add_subplot(grid[1, 1])
    lines = _message_view(main, s, mission, board, e, deviation_mm, norm)
    if len(deviation_mm):
        fig.colorbar(lines, ax=[main, magnified, close], label=DEVIATION_LABEL, fraction=0.025, pad=0.015)
        _magnified_view(magnified, e, deviation_mm, norm)
        _close_up(close, main, e, deviation_mm, norm)
    else:
        main.text(0.5, 0.5, "nothing written", ha="center", va="center", transform=main.transAxes, fontsize=11)
        magnified.set_axis_off()
        close.set_axis_off()
    fig.suptitle(f"written: path error RMS {summary['path_error_rms_mm']:.3f} mm, max {summary['path_error_max_mm']:.3f} mm "
                 f"(pen tip to glyph, truth, on the true board); force RMS error {summary['force_rms_error_n']:.3f} N\n"
                 f"message placed {e.offset_m[0] * -MM:+.1f} / {e.offset_m[1] * MM:+.1f} mm (along / up) from the plan, "
                 f"the glyphs moved by it", fontsize=9.5)
    return fig


def _message_view(ax: Axes, s: Session, mission: Mission, board: Board, e: WritingErrors, deviation_mm: np.ndarray,
                  norm: Normalize) -> LineCollection:
    _glyph_lines(ax, e.glyphs_ab_m, band=True)
    lines = _coloured_trace(ax, _as_read(e.path_ab_m), e.path_stroke, deviation_mm, norm, 1.6)
    _lifted(ax, s, mission, board)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("along the board, as read (mm)")
    ax.set_ylabel("up (mm)")
    ax.grid(alpha=0.3)
    ax.plot([], [], color=matplotlib.colormaps[CMAP](0.5), lw=1.6, label="pen tip (truth), coloured by its deviation")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=4, frameon=False)
    ax.set_title("true scale", fontsize=9, loc="left")
    _scale_bar(ax, 10.0, "10 mm", "upper right")
    return lines


def _lifted(ax: Axes, s: Session, mission: Mission, board: Board) -> None:
    """The pen's way between strokes, lifted (the move toward the board left out)."""
    state = s.last_state
    travel = [iv for iv in intervals(state, state["stamp_s"]) if mission.modes.get(iv.mode) is not None
              and mission.modes[iv.mode].scheme in ("move_to", "lift", "approach") and iv.mode != mission.initial]
    for i, iv in enumerate(travel[1:]):
        sel = (s.truth_t >= iv.start_s) & (s.truth_t <= iv.end_s)
        xy = _as_read((s.truth_pen[sel] - board.point_m) @ board.rotation[:, 1:])
        ax.plot(xy[:, 0], xy[:, 1], ":", color="C1", lw=0.8, label="pen lifted" if i == 0 else None)


def _magnified_view(ax: Axes, e: WritingErrors, deviation_mm: np.ndarray, norm: Normalize) -> None:
    k = magnification(float(np.max(deviation_mm, initial=0.0)))
    nearest = _as_read(e.nearest_ab_m)
    shown = nearest + k * (_as_read(e.path_ab_m) - nearest)
    _glyph_lines(ax, e.glyphs_ab_m, band=False)
    _coloured_trace(ax, shown, e.path_stroke, deviation_mm, norm, 1.2)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("along the board, as read (mm)")
    ax.set_ylabel("up (mm)")
    ax.grid(alpha=0.3)
    ax.set_title(f"deviation magnified ×{k}: each sample at its nearest glyph point + {k} × its deviation",
                 fontsize=9, loc="left")
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo - 0.25 * (hi - lo), hi)  # a free band for the scale bar
    _scale_bar(ax, k * 0.5, "0.5 mm of deviation")


def _close_up(ax: Axes, main: Axes, e: WritingErrors, deviation_mm: np.ndarray, norm: Normalize) -> None:
    """True scale around the largest deviation, with that deviation drawn and quoted."""
    i = int(np.argmax(deviation_mm))
    pen, near = _as_read(e.path_ab_m[i:i + 1])[0], _as_read(e.nearest_ab_m[i:i + 1])[0]
    half_mm = max(3.0 * deviation_mm[i], 0.5)
    _glyph_lines(ax, e.glyphs_ab_m, band=False)
    xy = _as_read(e.path_ab_m)
    _coloured_trace(ax, xy, e.path_stroke, deviation_mm, norm, 1.6)
    ax.scatter(xy[:, 0], xy[:, 1], c=deviation_mm, cmap=CMAP, norm=norm, s=7, zorder=3)
    ax.annotate("", pen, near, arrowprops=dict(arrowstyle="<->", color="C3", lw=1.0, shrinkA=0, shrinkB=0))
    ax.annotate(f"{deviation_mm[i]:.3f} mm", near, xytext=(-6, 6), textcoords="offset points", color="C3",
                fontsize=8.5, ha="right")
    ax.set_xlim(pen[0] - half_mm, pen[0] + half_mm)
    ax.set_ylim(pen[1] - half_mm, pen[1] + half_mm)
    ax.set_aspect("equal")
    ax.set_xlabel("along the board, as read (mm)")
    ax.grid(alpha=0.3)
    ax.set_title(f"close-up at the largest deviation\n(true scale, stroke {int(e.path_stroke[i]) + 1})", fontsize=9,
                 loc="left")
    _scale_bar(ax, _round_length(half_mm / 2), f"{_round_length(half_mm / 2):g} mm")
    main.indicate_inset((pen[0] - half_mm, pen[1] - half_mm, 2 * half_mm, 2 * half_mm), edgecolor="C3", alpha=1.0)
    main.annotate("close-up", (pen[0] - half_mm, pen[1] - half_mm), xytext=(-4, -4), textcoords="offset points",
                  color="C3", fontsize=8, va="top", ha="right")


def _round_length(mm: float) -> float:
    """The largest of 0.1, 0.2, 0.5, 1, 2, 5 ... mm not over ``mm``."""
    exponent = np.floor(np.log10(mm))
    for step in (5, 2, 1):
        if step * 10 ** exponent <= mm:
            return float(step * 10 ** exponent)
    return float(10 ** exponent)
