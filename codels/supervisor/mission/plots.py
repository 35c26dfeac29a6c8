"""The mission's pictures: ``mission.png`` (after the paper's Fig. 7: planned and actual pen
speeds, force reference and measured force, mode bands) and ``written.png`` (the pen's trace on
the board over the glyphs)."""

from __future__ import annotations

import os

import matplotlib
import matplotlib.patches
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from codels.supervisor.mission.automaton import Mission  # noqa: E402
from codels.supervisor.mission.figures import Interval, intervals, written_trace  # noqa: E402
from codels.supervisor.mission.session import Session  # noqa: E402
from codels.supervisor.schemes import Board  # noqa: E402

__all__ = ["plot_mission", "plot_written"]


def _colors(mission: Mission) -> dict[str, tuple]:
    cmap = plt.get_cmap("tab20")
    return {name: cmap(i % 20) for i, name in enumerate(mission.modes)}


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


def _bands(ax, spans: list[Interval], colors: dict, t0: float) -> None:
    for iv in spans:
        ax.axvspan(iv.start_s - t0, iv.end_s - t0, color=colors.get(iv.mode, "w"), alpha=0.18, lw=0)


def _mode_strip(ax, rows: list[tuple[str, list[Interval]]], colors: dict, t0: float) -> None:
    for y, (label, spans) in enumerate(rows):
        for iv in spans:
            width = iv.end_s - iv.start_s
            ax.broken_barh([(iv.start_s - t0, max(width, 1e-3))], (y - 0.4, 0.8), color=colors.get(iv.mode, "w"),
                           edgecolor="k", lw=0.3)
            if width > 2.5:
                ax.text(iv.start_s - t0 + width / 2, y, iv.mode.replace("_", " ").lower(), ha="center", va="center",
                        fontsize=7, clip_on=True)
    ax.set_yticks(range(len(rows)), [label for label, _ in rows], fontsize=8)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.invert_yaxis()


def _planned_spans(s: Session) -> list[Interval]:
    """The first complete plan (the perfect plan once the sensors were up)."""
    state = next((st for st in s.states if len(st["plan"]) > 1), s.states[0])
    return [Interval(p["mode"], p["stroke"], p["start_s"], p["end_s"]) for p in state["plan"] if p["end_s"] > p["start_s"]]


def plot_mission(s: Session, mission: Mission, board: Board, summary: dict, path: str | os.PathLike[str]) -> None:
    """``mission.png``: left, the whole mission; right, the first contact."""
    state = s.last_state
    t0, t_end = s.states[0]["stamp_s"], state["stamp_s"]
    spans = intervals(state, t_end)
    colors = _colors(mission)
    fig = plt.figure(figsize=(15, 9.5))
    grid = fig.add_gridspec(4, 2, width_ratios=(2.6, 1), height_ratios=(0.7, 1, 1, 1.2), hspace=0.12, wspace=0.16)
    strip = fig.add_subplot(grid[0, 0])
    axes = [fig.add_subplot(grid[i, 0], sharex=strip) for i in (1, 2, 3)]
    _mode_strip(strip, [("plan", _planned_spans(s)), ("actual", spans)], colors, t0)
    strip.set_title(f"{mission.name}: {summary['outcome']}, {summary['sim_time_s']:.1f} s simulated in "
                    f"{summary['wall_time_s']:.1f} s" + (f": {summary['reason']}" if summary.get("reason") else "")
                    + f"\n{_headline(summary)}", fontsize=9.5)
    ref_n, ref_a = _speeds(s.tel_t, s.tel_xi_des[:, :3], board, 1)
    ref_n, ref_a = _median3(ref_n), _median3(ref_a)
    act_n, act_a = _speeds(s.truth_t, s.truth_pen, board, 4)
    truth_f = s.truth_force @ -board.normal
    series = [
        (axes[0], "speed towards the board (cm/s)", [(s.tel_t, 100 * ref_n, "planned", "C0", "--"),
                                                     (s.truth_t, 100 * act_n, "actual (truth)", "C0", "-")]),
        (axes[1], "speed along the board (cm/s)", [(s.tel_t, 100 * ref_a, "planned", "C2", "--"),
                                                   (s.truth_t, 100 * act_a, "actual (truth)", "C2", "-")]),
        (axes[2], "normal force (N)", [(s.tel_t, s.tel_f_des[:, 0], "reference f*", "k", "--"),
                                       (s.tel_t, s.tel_f[:, 0], "measured (force sensor)", "C3", "-"),
                                       (s.truth_t, truth_f, "true (twin)", "C1", "-")]),
    ]
    for ax, label, lines in series:
        _bands(ax, spans, colors, t0)
        for t, y, name, color, style in lines:
            ax.plot(t - t0, y, style, color=color, lw=0.9 if style == "-" else 1.1, label=name)
        ax.set_ylabel(label, fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
    for ax in axes[:2]:
        ax.set_yscale("symlog", linthresh=1.0, linscale=1.5)
        ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    _modes_legend(fig.add_subplot(grid[0, 1]), {m: colors[m] for m in mission.modes if any(iv.mode == m for iv in spans)})
    axes[-1].set_xlabel("mission time (s)")
    strip.set_xlim(0, t_end - t0)
    for ax in [strip, *axes[:-1]]:
        plt.setp(ax.get_xticklabels(), visible=False)
    _contact_zoom(fig, grid, s, spans, colors, summary, board, (ref_n, act_n, truth_f), t0)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _modes_legend(ax, colors: dict) -> None:
    ax.axis("off")
    handles = [matplotlib.patches.Patch(color=c, label=m.replace("_", " ").lower()) for m, c in colors.items()]
    ax.legend(handles=handles, loc="center", fontsize=7.5, ncol=3, frameon=False, handlelength=1.0,
              columnspacing=1.0, title="modes", title_fontsize=8)


def _headline(summary: dict) -> str:
    contacts = summary.get("contacts") or []
    return (f"{summary.get('strokes_written', 0)} of {summary.get('strokes', 0)} strokes, {len(contacts)} contacts "
            f"(peak {summary.get('peak_force_over_fstar', 0):.2f} f*), force RMS error {summary.get('force_rms_error_n', 0):.3f} N, "
            f"path error RMS {summary.get('path_error_rms_mm', 0):.2f} mm, "
            f"{sum(t['in_window'] for t in summary.get('transitions', []))} of {len(summary.get('transitions', []))} "
            f"transitions in their window")


def _contact_zoom(fig, grid, s: Session, spans, colors, summary: dict, board: Board, signals, t0: float) -> None:
    ref_n, act_n, truth_f = signals
    contacts = summary.get("contacts") or []
    ax_v = fig.add_subplot(grid[1:3, 1])
    ax_f = fig.add_subplot(grid[3, 1], sharex=ax_v)
    if not contacts:
        ax_v.text(0.5, 0.5, "no contact", ha="center", va="center", transform=ax_v.transAxes)
        return
    c = contacts[0]
    lo, hi = c["t_s"] - 1.5, c["t_s"] + 1.0
    for ax in (ax_v, ax_f):
        _bands(ax, [iv for iv in spans if iv.end_s > lo and iv.start_s < hi], colors, t0)
        ax.grid(alpha=0.3)
    tel = (s.tel_t >= lo) & (s.tel_t <= hi)
    tru = (s.truth_t >= lo) & (s.truth_t <= hi)
    ax_v.plot(s.tel_t[tel] - t0, 1000 * ref_n[tel], "--", color="C0", label="planned")
    ax_v.plot(s.truth_t[tru] - t0, 1000 * act_n[tru], color="C0", lw=0.9, label="actual (truth)")
    ax_v.set_ylabel("speed towards the board (mm/s)", fontsize=9)
    ax_v.set_title(f"first contact: peak {c['peak_force_n']:.2f} N = {c['peak_force_over_fstar']:.2f} f*, "
                   f"at {1000 * c['speed_mps']:.1f} mm/s", fontsize=9)
    ax_v.legend(fontsize=7)
    ax_f.plot(s.tel_t[tel] - t0, s.tel_f_des[tel, 0], "--", color="k", label="reference f*")
    ax_f.plot(s.tel_t[tel] - t0, s.tel_f[tel, 0], color="C3", lw=0.9, label="measured")
    ax_f.plot(s.truth_t[tru] - t0, truth_f[tru], color="C1", lw=0.9, label="true")
    ax_f.set_ylabel("normal force (N)", fontsize=9)
    ax_f.set_xlabel("mission time (s)")
    ax_f.legend(fontsize=7)
    ax_v.set_xlim(lo - t0, hi - t0)
    plt.setp(ax_v.get_xticklabels(), visible=False)


def plot_written(s: Session, mission: Mission, board: Board, summary: dict, path: str | os.PathLike[str]) -> None:
    """``written.png``: the pen tip while writing (truth, on the true board) over the glyphs, as
    a reader facing the board sees it (board coordinate ``a`` points to the robot's left)."""
    state = s.last_state
    ab, strokes, glyphs, offset = written_trace(s, mission, state, board, state["stamp_s"])
    fig, ax = plt.subplots(figsize=(10, 4.8))
    for i, g in enumerate(glyphs):
        ax.plot(-1000 * g[:, 0], 1000 * g[:, 1], color="0.75", lw=7, solid_capstyle="round",
                label="glyphs (Hershey futural)" if i == 0 else None)
    for k in sorted(set(strokes.tolist())):
        sel = strokes == k
        ax.plot(-1000 * ab[sel, 0], 1000 * ab[sel, 1], color="C0", lw=1.2, label="pen tip (truth)" if k == 0 else None)
    travel = [iv for iv in intervals(state, state["stamp_s"]) if mission.modes.get(iv.mode) is not None
              and mission.modes[iv.mode].scheme in ("move_to", "lift", "approach") and iv.mode != mission.initial]
    for i, iv in enumerate(travel[1:]):
        sel = (s.truth_t >= iv.start_s) & (s.truth_t <= iv.end_s)
        p = (s.truth_pen[sel] - board.point_m) @ board.rotation[:, 1:]
        ax.plot(-1000 * p[:, 0], 1000 * p[:, 1], ":", color="C1", lw=0.8, label="pen lifted" if i == 0 else None)
    ax.set_aspect("equal")
    ax.set_xlabel("along the board, as read (mm)")
    ax.set_ylabel("up (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=3, frameon=False)
    ax.set_title(f"written: path error RMS {summary['path_error_rms_mm']:.2f} mm, max {summary['path_error_max_mm']:.2f} mm; "
                 f"force RMS error {summary['force_rms_error_n']:.2f} N\nmessage placed "
                 f"{offset[0] * -1e3:+.1f} / {offset[1] * 1e3:+.1f} mm from the plan", fontsize=9)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
