"""The mission's pictures: ``mission.png`` (after the paper's Fig. 7: planned and actual pen
speeds, force reference, measured and true force, the errors ``summary.json`` quotes, mode
bands) and ``written.png`` (the pen's trace on the board over the glyphs, coloured by its
deviation, the deviation magnified, a close-up at the largest one:
:mod:`h2bis.report.written`).

Every axis is linear; a speed axis whose range would crush the rest (the move toward the board,
ten times faster than anything near it) is split in two linear ranges, and says so. One unit a
quantity: speeds in mm/s, forces in N, positions and path errors in mm, times in s on the
mission's clock (the samples' stamps: simulated time under lockstep). The ``*_figure`` functions return the matplotlib Figure (tests inspect it);
``plot_*`` write it.
"""

from __future__ import annotations

import os

import matplotlib
import matplotlib.patches
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

from codels.supervisor.mission.automaton import Mission
from codels.supervisor.schemes import Board
from h2bis.report.figures import Interval, WritingErrors, intervals, writing_errors
from h2bis.report.session import Session
from h2bis.report.written import written_figure

__all__ = ["plot_mission", "plot_written", "mission_figure", "written_figure", "SPLIT_NOTE"]

MM = 1e3
"""mm per m."""
SPLIT_NOTE = "split axis"
"""In the label of a speed axis drawn in two linear ranges."""
SPLIT_RATIO = 3.0
"""A speed axis is split when its largest value is this many times the largest one outside
the free moves."""
GAP_PERIODS = 4
"""A series is broken (no line drawn) where consecutive samples are this many periods apart."""
PNG = {"compress_level": 1}
"""The pictures' PNG encoding: zlib's fastest level, the same pixels as the default (6); on the
nominal mission, savefig of mission.png 2.05 -> 1.36 s of CPU, its file 11 % larger."""
LABEL_X = -0.075
"""Where the left column's y labels stand (axes fraction): aligned, whatever the tick widths."""


def plot_mission(s: Session, mission: Mission, board: Board, summary: dict, path: str | os.PathLike[str],
                 errors: WritingErrors | None = None) -> None:
    mission_figure(s, mission, board, summary, errors).savefig(path, dpi=110, bbox_inches="tight", pil_kwargs=PNG)


def plot_written(s: Session, mission: Mission, board: Board, summary: dict, path: str | os.PathLike[str],
                 errors: WritingErrors | None = None) -> None:
    written_figure(s, mission, board, summary, errors).savefig(path, dpi=120, bbox_inches="tight", pil_kwargs=PNG)


def mode_colors(mission: Mission) -> dict[str, tuple]:
    """A light colour per mode, distinct hues (tab20's light half, then its dark half)."""
    cmap = matplotlib.colormaps["tab20"]
    order = [*range(1, 20, 2), *range(0, 20, 2)]
    return {name: cmap(order[i % 20]) for i, name in enumerate(mission.modes)}


def mode_label(mode: str) -> str:
    return mode.replace("_", " ").lower()


def with_gaps(t: np.ndarray, y: np.ndarray, period_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``t, y`` with a NaN between samples more than :data:`GAP_PERIODS` periods apart, so that
    no line is drawn across the gap (the period: the median spacing)."""
    if len(t) < 2:
        return t, y
    dt = np.diff(t)
    period_s = period_s or float(np.median(dt))
    cuts = np.flatnonzero(dt > GAP_PERIODS * period_s) + 1
    return np.insert(t.astype(float), cuts, np.nan), np.insert(y.astype(float), cuts, np.nan, axis=0)


# -- signals ---------------------------------------------------------------------------------
def _smoothed(x: np.ndarray, n: int) -> np.ndarray:
    if len(x) < n or n <= 1:
        return x
    kernel = np.ones(n) / n
    return np.apply_along_axis(lambda c: np.convolve(c, kernel, mode="same"), 0, x)


def _median3(x: np.ndarray) -> np.ndarray:
    """Removes one-sample spikes (reference jumps at mode switches)."""
    if len(x) < 3:
        return x
    stacked = np.stack((np.roll(x, 1, axis=0), x, np.roll(x, -1, axis=0)))
    out = np.median(stacked, axis=0)
    out[0], out[-1] = x[0], x[-1]
    return out


def _velocity(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    if len(t) < 2:
        return np.zeros_like(p)
    return np.gradient(p, t, axis=0)


def _speeds(t: np.ndarray, p: np.ndarray, board: Board, smooth: int) -> tuple[np.ndarray, np.ndarray]:
    """Speed towards the board (along the inward normal) and along it (in-plane norm), m/s."""
    v = _smoothed(_velocity(t, p), smooth)
    normal = v @ -board.normal
    along = np.linalg.norm(v @ board.rotation[:, 1:], axis=1)
    return normal, along


def _in_spans(t: np.ndarray, spans: list[Interval]) -> np.ndarray:
    inside = np.zeros(len(t), bool)
    for iv in spans:
        inside |= (t >= iv.start_s) & (t <= iv.end_s)
    return inside


def _free_moves(mission: Mission, spans: list[Interval]) -> list[Interval]:
    return [iv for iv in spans if mission.modes.get(iv.mode) is not None and mission.modes[iv.mode].scheme == "move_to"]


def _planned_spans(s: Session) -> list[Interval]:
    """The first complete plan (the perfect plan once the sensors were up)."""
    state = next((st for st in s.states if len(st["plan"]) > 1), s.states[0])
    return [Interval(p["mode"], p["stroke"], p["start_s"], p["end_s"]) for p in state["plan"] if p["end_s"] > p["start_s"]]


# -- mission.png -----------------------------------------------------------------------------
class _Panels:
    """The axes of ``mission.png``: the left column over the whole mission, the right one
    around the first contact."""

    def __init__(self, fig: Figure, split: bool):
        heights = (0.62, 0.5, 1.0, 0.95, 1.15, 0.75, 0.75)
        outer = fig.add_gridspec(1, 2, width_ratios=(2.6, 1), wspace=0.2, left=0.07, right=0.98, top=0.93,
                                 bottom=0.06)
        left = outer[0, 0].subgridspec(len(heights), 1, height_ratios=heights, hspace=0.16)
        right = outer[0, 1].subgridspec(4, 1, height_ratios=(0.62, 2.45, 1.15, 1.25), hspace=0.32)
        self.strip = fig.add_subplot(left[0])
        share = {"sharex": self.strip}
        if split:
            self.toward_hi: Axes | None = fig.add_subplot(left[1], **share)
            self.toward = fig.add_subplot(left[2], **share)
        else:
            self.toward_hi = None
            self.toward = fig.add_subplot(left[1:3], **share)
        self.along = fig.add_subplot(left[3], **share)
        self.force = fig.add_subplot(left[4], **share)
        self.force_error = fig.add_subplot(left[5], **share)
        self.path_error = fig.add_subplot(left[6], **share)
        self.modes = fig.add_subplot(right[0])
        self.zoom_speed = fig.add_subplot(right[1])
        self.zoom_force = fig.add_subplot(right[2], sharex=self.zoom_speed)
        self.per_stroke = fig.add_subplot(right[3])

    @property
    def timed(self) -> list[Axes]:
        """The left column's time plots, top to bottom."""
        return [a for a in (self.toward_hi, self.toward, self.along, self.force, self.force_error, self.path_error) if a]


def mission_figure(s: Session, mission: Mission, board: Board, summary: dict,
                   errors: WritingErrors | None = None) -> Figure:
    """``mission.png``; ``s`` has mission states (the report draws nothing without); ``errors``:
    :func:`~h2bis.report.figures.writing_errors`'s, if the caller has them."""
    state = s.last_state
    t0, t_end = s.states[0]["stamp_s"], state["stamp_s"]
    spans = intervals(state, t_end)
    colors = mode_colors(mission)
    ref_n, ref_a = _speeds(s.tel_t, s.tel_xi_des[:, :3], board, 1)
    ref_n, ref_a = _median3(ref_n), _median3(ref_a)
    act_n, act_a = _speeds(s.truth_t, s.truth_pen, board, 4)
    truth_f = s.truth_force @ -board.normal
    errors = errors if errors is not None else writing_errors(s, mission, board, float(summary["f_star_n"]))
    calm = ~_in_spans(s.truth_t, _free_moves(mission, spans))
    near_mm_s = MM * max(float(np.max(np.abs(act_n[calm]), initial=0.0)), 1e-3)
    split = MM * float(np.max(np.abs(act_n), initial=0.0)) > SPLIT_RATIO * near_mm_s

    fig = Figure(figsize=(15, 12.5))
    FigureCanvasAgg(fig)
    ax = _Panels(fig, split)
    fig.suptitle(_title(mission, summary), fontsize=10.5)
    _mode_strip(ax.strip, [("plan", _planned_spans(s)), ("actual", spans)], colors, t0)
    for a in ax.timed:
        _bands(a, spans, colors, t0)
        a.grid(alpha=0.3)
    toward = [(s.tel_t, MM * ref_n, "planned", "C0", "--", 1.1), (s.truth_t, MM * act_n, "actual (truth)", "C0", "-", 0.9)]
    for a in (ax.toward_hi, ax.toward):
        if a is not None:
            _lines(a, toward, t0)
    if ax.toward_hi is not None:
        _split_speed_axes(ax.toward_hi, ax.toward, near_mm_s, MM * float(np.max(np.abs(act_n))))
    else:
        ax.toward.set_ylabel("pen speed towards\nthe board (mm/s)", fontsize=9)
    ax.toward.axhline(0, color="0.3", lw=0.6)
    _legend(ax.toward_hi or ax.toward)
    _lines(ax.along, [(s.tel_t, MM * ref_a, "planned", "C2", "--", 1.1),
                      (s.truth_t, MM * act_a, "actual (truth)", "C2", "-", 0.9)], t0)
    ax.along.set_ylabel("pen speed along\nthe board (mm/s)", fontsize=9)
    _headroom(ax.along, 0.45)
    _legend(ax.along)
    _force_lines(ax.force, s, truth_f, t0, slice(None), slice(None))
    ax.force.set_ylabel("normal force (N)", fontsize=9)
    _headroom(ax.force, 0.5)
    _legend(ax.force)
    _error_panels(ax.force_error, ax.path_error, errors, summary, t0)
    for a in ax.timed:
        a.yaxis.set_label_coords(LABEL_X, 0.5 if a is not ax.toward or ax.toward_hi is None else _pair_middle(ax))
    ax.strip.set_xlim(0, t_end - t0)
    for a in [ax.strip, *ax.timed[:-1]]:
        a.tick_params(labelbottom=False)
    ax.path_error.set_xlabel("mission time (s)")
    _modes_legend(ax.modes, {m: colors[m] for m in mission.modes if any(iv.mode == m for iv in spans)})
    _contact_zoom(ax.zoom_speed, ax.zoom_force, s, spans, colors, summary, (ref_n, act_n, truth_f), t0)
    _per_stroke(ax.per_stroke, errors, summary)
    return fig


def _title(mission: Mission, summary: dict) -> str:
    contacts = summary.get("contacts") or []
    transitions = summary.get("transitions", [])
    reason = f": {summary['reason']}" if summary.get("reason") else ""
    return (f"{mission.name}: {summary['outcome']}{reason}, {summary['sim_time_s']:.1f} s simulated in "
            f"{summary['wall_time_s']:.1f} s wall time\n{summary.get('strokes_written', 0)} of "
            f"{summary.get('strokes', 0)} strokes, {len(contacts)} contacts (peak "
            f"{summary.get('peak_force_over_fstar', 0):.2f} f*), force RMS error "
            f"{summary.get('force_rms_error_n', 0):.3f} N, path error RMS {summary.get('path_error_rms_mm', 0):.3f} mm "
            f"/ max {summary.get('path_error_max_mm', 0):.3f} mm, "
            f"{sum(t['in_window'] for t in transitions)} of {len(transitions)} transitions in their window")


def _lines(ax: Axes, lines: list, t0: float) -> None:
    for t, y, name, color, style, width in lines:
        ax.plot(*with_gaps(t - t0, y), style, color=color, lw=width, label=name)


def _legend(ax: Axes) -> None:
    ax.legend(fontsize=7.5, loc="upper right", ncol=3, framealpha=0.9)


def _headroom(ax: Axes, fraction: float) -> None:
    """Room above the data for a legend that hides none of it."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + fraction * (hi - lo))


def _pair_middle(ax: _Panels) -> float:
    """The middle of the split speed axes, in the lower one's axes fraction."""
    lo, hi = ax.toward.get_position(), ax.toward_hi.get_position()
    return ((lo.y0 + hi.y1) / 2 - lo.y0) / lo.height


def _split_speed_axes(hi: Axes, lo: Axes, near_mm_s: float, peak_mm_s: float) -> None:
    """Two linear ranges of one axis: up to the free moves' peak above, the rest below; the
    spines between them cut, with the usual diagonal marks, and the label says so."""
    bound = 1.3 * near_mm_s
    lo.set_ylim(-bound, bound)
    hi.set_ylim(bound, 1.12 * peak_mm_s)
    hi.spines["bottom"].set_visible(False)
    lo.spines["top"].set_visible(False)
    hi.tick_params(bottom=False)
    marks = dict(marker=[(-1, -0.5), (1, 0.5)], markersize=10, linestyle="none", color="k", mec="k", mew=1,
                 clip_on=False)
    hi.plot([0, 1], [0, 0], transform=hi.transAxes, **marks)
    lo.plot([0, 1], [1, 1], transform=lo.transAxes, **marks)
    lo.set_ylabel(f"pen speed towards the board (mm/s)\n{SPLIT_NOTE}: two linear ranges", fontsize=9)


def _force_lines(ax: Axes, s: Session, truth_f: np.ndarray, t0: float, tel: slice | np.ndarray,
                 tru: slice | np.ndarray) -> None:
    """Reference dashed, measured wide and translucent, true thin and dark over it: both seen."""
    ax.plot(*with_gaps(s.tel_t[tel] - t0, s.tel_f_des[tel, 0]), "--", color="0.35", lw=1.1, label="reference f*")
    ax.plot(*with_gaps(s.tel_t[tel] - t0, s.tel_f[tel, 0]), color="C3", lw=3.0, alpha=0.45,
            solid_capstyle="butt", label="measured (force sensor)")
    ax.plot(*with_gaps(s.truth_t[tru] - t0, truth_f[tru]), color="navy", lw=0.7, label="true (twin)")


def _say(ax: Axes, text: str) -> None:
    """An empty panel, saying why."""
    ax.set_axis_off()
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9)


def _error_panels(force_ax: Axes, path_ax: Axes, e: WritingErrors, summary: dict, t0: float) -> None:
    """The errors the title and ``summary.json`` quote, over time, with their RMS and max."""
    for ax in (force_ax, path_ax):
        if not len(e.force_t_s):
            ax.text(0.5, 0.5, "nothing written: no error to show", ha="center", va="center", transform=ax.transAxes,
                    fontsize=9)
    force_ax.plot(*with_gaps(e.force_t_s - t0, e.force_error_n), color="navy", lw=0.6, label="true force - f*")
    rms_n = summary.get("force_rms_error_n", 0.0)
    for sign in (1, -1):
        force_ax.axhline(sign * rms_n, color="C3", lw=1.0, ls="--", label=f"±RMS {rms_n:.3f} N" if sign > 0 else None)
    force_ax.axhline(0, color="0.3", lw=0.6)
    force_ax.set_ylabel("force error\nwriting (N)", fontsize=9)
    _headroom(force_ax, 0.5)
    force_ax.legend(fontsize=7.5, loc="upper right", ncol=2, framealpha=0.9)
    path_mm = MM * e.path_error_m
    path_ax.plot(*with_gaps(e.path_t_s - t0, path_mm), color="C4", lw=0.8, label="pen tip to glyph")
    path_ax.axhline(summary.get("path_error_rms_mm", 0.0), color="C3", lw=1.0, ls="--",
                    label=f"RMS {summary.get('path_error_rms_mm', 0.0):.3f} mm")
    if len(path_mm):
        i = int(np.argmax(path_mm))
        path_ax.plot(e.path_t_s[i] - t0, path_mm[i], "v", color="C3", ms=6,
                     label=f"max {summary.get('path_error_max_mm', 0.0):.3f} mm")
    path_ax.set_ylim(0, None)
    path_ax.set_ylabel("path error\nwriting (mm)", fontsize=9)
    _headroom(path_ax, 0.5)
    path_ax.legend(fontsize=7.5, loc="upper right", ncol=3, framealpha=0.9)


def _bands(ax: Axes, spans: list[Interval], colors: dict, t0: float, alpha: float = 0.3) -> None:
    for iv in spans:
        ax.axvspan(iv.start_s - t0, iv.end_s - t0, color=colors.get(iv.mode, "w"), alpha=alpha, lw=0)


def _mode_strip(ax: Axes, rows: list[tuple[str, list[Interval]]], colors: dict, t0: float) -> None:
    for y, (label, spans) in enumerate(rows):
        for iv in spans:
            width = iv.end_s - iv.start_s
            ax.broken_barh([(iv.start_s - t0, max(width, 1e-3))], (y - 0.4, 0.8), color=colors.get(iv.mode, "w"),
                           edgecolor="0.3", lw=0.3)
            if width > 2.5:
                ax.text(iv.start_s - t0 + width / 2, y, mode_label(iv.mode), ha="center", va="center",
                        fontsize=7.5, clip_on=True)
    ax.set_yticks(range(len(rows)), [label for label, _ in rows], fontsize=8.5)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.invert_yaxis()
    ax.set_title("modes: planned (the first complete plan) and actual", fontsize=9, loc="left")


def _modes_legend(ax: Axes, colors: dict) -> None:
    ax.axis("off")
    handles = [matplotlib.patches.Patch(facecolor=c, edgecolor="0.3", lw=0.3, label=mode_label(m))
               for m, c in colors.items()]
    ax.legend(handles=handles, loc="center", fontsize=8, ncol=3, frameon=False, handlelength=1.2,
              columnspacing=1.0, title="modes (in their order)", title_fontsize=8.5)


def _contact_zoom(ax_v: Axes, ax_f: Axes, s: Session, spans, colors, summary: dict, signals, t0: float) -> None:
    ref_n, act_n, truth_f = signals
    contacts = summary.get("contacts") or []
    if not contacts:
        _say(ax_v, "no contact: nothing to zoom on")
        ax_f.axis("off")
        return
    c = contacts[0]
    lo, hi = c["t_s"] - 1.5, c["t_s"] + 1.0
    near = [iv for iv in spans if iv.end_s > lo and iv.start_s < hi]
    for ax in (ax_v, ax_f):
        _bands(ax, near, colors, t0)
        ax.grid(alpha=0.3)
    for iv in near:
        middle = (max(iv.start_s, lo) + min(iv.end_s, hi)) / 2 - t0
        ax_v.text(middle, 0.97, mode_label(iv.mode), transform=ax_v.get_xaxis_transform(), ha="center", va="top",
                  fontsize=8, rotation=90 if min(iv.end_s, hi) - max(iv.start_s, lo) < 0.35 else 0)
    tel = (s.tel_t >= lo) & (s.tel_t <= hi)
    tru = (s.truth_t >= lo) & (s.truth_t <= hi)
    _lines(ax_v, [(s.tel_t[tel], MM * ref_n[tel], "planned", "C0", "--", 1.1),
                  (s.truth_t[tru], MM * act_n[tru], "actual (truth)", "C0", "-", 0.9)], t0)
    ax_v.axvline(c["t_s"] - t0, color="k", lw=0.8, ls=":", label="first touch")
    _headroom(ax_v, 0.12)
    ax_v.set_ylabel("pen speed towards the board (mm/s)", fontsize=9)
    ax_v.set_title(f"first contact: peak {c['peak_force_n']:.2f} N = {c['peak_force_over_fstar']:.2f} f*, "
                   f"touching at {MM * c['speed_mps']:.1f} mm/s", fontsize=9)
    ax_v.legend(fontsize=7.5, loc="center left")
    _force_lines(ax_f, s, truth_f, t0, tel, tru)
    ax_f.axvline(c["t_s"] - t0, color="k", lw=0.8, ls=":")
    ax_f.set_ylabel("normal force (N)", fontsize=9)
    ax_f.set_xlabel("mission time (s)")
    ax_f.legend(fontsize=7, loc="center left")
    ax_v.set_xlim(lo - t0, hi - t0)
    ax_v.tick_params(labelbottom=False)


def _per_stroke(ax: Axes, e: WritingErrors, summary: dict) -> None:
    """Path error RMS and max of each stroke, mm."""
    strokes = sorted(set(e.path_stroke.tolist()))
    if not strokes:
        _say(ax, "nothing written")
        return
    path_mm = MM * e.path_error_m
    rms = [float(np.sqrt(np.mean(np.square(path_mm[e.path_stroke == k])))) for k in strokes]
    peak = [float(np.max(path_mm[e.path_stroke == k])) for k in strokes]
    x = np.arange(len(strokes))
    ax.bar(x - 0.2, rms, 0.4, color="C4", label="RMS")
    ax.bar(x + 0.2, peak, 0.4, color="C4", alpha=0.45, label="max")
    ax.axhline(summary.get("path_error_rms_mm", 0.0), color="C3", lw=1.0, ls="--", label="RMS, all strokes")
    ax.set_xticks(x, [str(k + 1) for k in strokes])
    ax.set_xlabel("stroke")
    ax.set_ylabel("path error (mm)", fontsize=9)
    ax.set_title("path error per stroke", fontsize=9)
    _headroom(ax, 0.35)
    ax.legend(fontsize=7.5, loc="upper right", ncol=3)
    ax.grid(alpha=0.3, axis="y")
