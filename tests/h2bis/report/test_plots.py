"""The mission's pictures, from a real run: one short mission (the message "L", the twin in
lockstep, every component in its own process, recorded) launched once for the module; the
figures inspected as matplotlib Figures (labels, scales, the data of the error panels), and
redrawn from the run folder without changing its summary."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from codels.supervisor.mission.automaton import load as load_mission
from h2bis.report.figures import summarize, writing_errors
from h2bis.report.plots import SPLIT_NOTE, mission_figure, with_gaps
from h2bis.report.report import DEFAULT_MISSION, mission_arguments, redraw, true_board
from h2bis.report.session import read_session
from h2bis.report.written import DEVIATION_LABEL, magnification, written_figure
from codels.supervisor.go_and_write import mission_path
from genomz.deploy import load as load_deployment
from genomz.procs import stop_processes
from tests.support import ROOT, unique_ns

LAUNCH_TIMEOUT_S = 300.0
UNIT = re.compile(r"\((mm|mm/s|N|s)[,)]")
"""A unit in an axis label: ``speed (mm/s)``, ``time (s, simulated)``."""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("mission") / "run"
    command = [sys.executable, "-m", "genomz.cli", "launch", str(ROOT / "deploy" / "blackboard.toml"),
               "--run-dir", str(folder), "--set", f"namespace={unique_ns('plots')}", "--set", "mission.args.message=L"]
    proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = proc.communicate(timeout=LAUNCH_TIMEOUT_S)
    finally:  # the launcher stops what it started on SIGINT or SIGTERM
        stop_processes([proc], [(signal.SIGINT, 30.0), (signal.SIGTERM, 30.0), (signal.SIGKILL, 5.0)])
    assert proc.returncode == 0 and (folder / "summary.json").exists(), out[-3000:]
    return folder


@pytest.fixture(scope="module")
def parts(run_dir):
    deployment = load_deployment(run_dir / "deployment.toml")
    mission = load_mission(mission_path(mission_arguments(deployment).get("mission_file", DEFAULT_MISSION)))
    summary = json.loads((run_dir / "summary.json").read_text())
    return read_session(run_dir / "session.mcap"), mission, true_board(deployment), summary


def _axes_by_label(fig: Figure, start: str) -> Axes:
    found = [a for a in fig.axes if a.get_ylabel().startswith(start)]
    assert len(found) == 1, [a.get_ylabel() for a in fig.axes]
    return found[0]


def _plotted(ax: Axes, label: str) -> np.ndarray:
    line = next(line for line in ax.get_lines() if line.get_label() == label)
    y = np.asarray(line.get_ydata(), float)
    return y[~np.isnan(y)]


def test_the_launch_writes_both_pictures(run_dir):
    for name in ("mission.png", "written.png"):
        assert (run_dir / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_mission_axes_are_linear_with_units_and_the_split_one_says_so(parts):
    fig = mission_figure(*parts)
    plots = [a for a in fig.axes if a.get_lines() or a.patches]
    labelled = [a for a in plots if a.get_ylabel()]
    assert len(labelled) >= 8
    for ax in labelled:
        assert ax.get_yscale() == "linear" and ax.get_xscale() == "linear", ax.get_ylabel()
        assert UNIT.search(ax.get_ylabel()), ax.get_ylabel()
    speeds = [a.get_ylabel() for a in labelled if "speed" in a.get_ylabel()]
    assert speeds and all("(mm/s" in label for label in speeds)  # one unit for every speed
    split = [a for a in labelled if SPLIT_NOTE in a.get_ylabel()]
    assert len(split) == 1  # the move toward the board is ten times faster than the rest
    assert all(UNIT.search(a.get_xlabel()) for a in fig.axes if a.get_xlabel() not in ("", "stroke"))


def test_measured_and_true_force_are_both_visible(parts):
    fig = mission_figure(*parts)
    panels = [a for a in fig.axes if a.get_ylabel() == "normal force (N)"]
    assert len(panels) == 2  # the whole mission, the first contact
    for ax in panels:
        lines = {line.get_label(): line for line in ax.get_lines()}
        measured, true = lines["measured (force sensor)"], lines["true (twin)"]
        assert measured.get_linewidth() > 2 * true.get_linewidth() and measured.get_alpha() < 1
        assert ax.get_lines().index(true) > ax.get_lines().index(measured)  # drawn over it


def test_the_error_panels_hold_the_errors_the_summary_quotes(parts):
    s, mission, board, summary = parts
    fig = mission_figure(*parts)
    force = _plotted(_axes_by_label(fig, "force error"), "true force - f*")
    assert force.size > 100
    assert round(float(np.sqrt(np.mean(force ** 2))), 4) == summary["force_rms_error_n"]
    path_mm = _plotted(_axes_by_label(fig, "path error\nwriting (mm)"), "pen tip to glyph")
    assert round(float(np.sqrt(np.mean(path_mm ** 2))), 3) == summary["path_error_rms_mm"]
    assert round(float(np.max(path_mm)), 3) == summary["path_error_max_mm"]
    e = writing_errors(s, mission, board, summary["f_star_n"])
    assert len(e.path_t_s) == len(e.path_error_m) == len(e.path_stroke) == path_mm.size


def test_written_shows_the_deviation_in_colour_magnified_and_with_scale_bars(parts):
    fig = written_figure(*parts)
    colorbars = [a for a in fig.axes if a.get_ylabel() == DEVIATION_LABEL]
    assert len(colorbars) == 1
    views = [a for a in fig.axes if a.get_xlabel().startswith("along the board")]
    assert len(views) == 3 and all(a.get_aspect() == 1.0 for a in views)
    bars = [[c for c in a.get_children() if isinstance(c, AnchoredSizeBar)] for a in views]
    assert all(len(b) == 1 for b in bars)
    k = magnification(parts[3]["path_error_max_mm"])
    assert k >= 2 and any(f"×{k}" in a.get_title(loc="left") for a in views)
    assert any(a.collections and a.collections[0].get_array() is not None for a in views)  # coloured


def test_redrawing_a_run_folder_leaves_its_summary_as_it_was(run_dir, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    before = (copy / "summary.json").read_text()
    (copy / "mission.png").unlink()
    (copy / "written.png").unlink()
    summary = redraw(copy)
    assert (copy / "summary.json").read_text() == before
    assert summary == json.loads(before)
    assert (copy / "mission.png").stat().st_size > 10_000 and (copy / "written.png").stat().st_size > 10_000


def test_with_gaps_breaks_the_line_between_distant_samples():
    t = np.array([0.0, 0.01, 0.02, 1.0, 1.01])
    tg, yg = with_gaps(t, t * 2)
    assert np.isnan(tg[3]) and np.isnan(yg[3]) and len(tg) == 6
    assert np.array_equal(tg[~np.isnan(tg)], t)


def test_magnification_draws_the_largest_deviation_at_most_5_mm():
    assert [magnification(x) for x in (0.0, 0.445, 0.083, 3.0, 10.0)] == [1, 10, 50, 1, 1]


def _stopped_after(s, n: int):
    """The session as if the mission had stopped at its ``n``-th state (the recording ends there)."""
    end_s = s.states[n]["stamp_s"]
    cut = dataclasses.replace(s, states=s.states[:n + 1], state_log_s=s.state_log_s[:n + 1])
    for name in ("truth_base", "truth_pen", "truth_force"):
        setattr(cut, name, getattr(s, name)[s.truth_t <= end_s])
    for name in ("tel_xi", "tel_xi_des", "tel_f", "tel_f_des", "tel_manipulability", "tel_impact", "tel_board_distance"):
        setattr(cut, name, getattr(s, name)[s.tel_t <= end_s])
    cut.truth_t, cut.tel_t = s.truth_t[s.truth_t <= end_s], s.tel_t[s.tel_t <= end_s]
    return cut


def test_a_mission_stopped_before_any_contact_is_drawn_saying_so(parts):
    s, mission, board, _ = parts
    stopped = _stopped_after(s, 2)  # INIT, MOVE, PREPARE: no contact came
    summary = summarize(stopped, mission, board, 5.0)
    assert summary["outcome"] == "premature_stop" and summary["strokes_written"] == 0 and not summary["contacts"]
    texts = [t.get_text() for a in mission_figure(stopped, mission, board, summary).axes for t in a.texts]
    assert "no contact: nothing to zoom on" in texts and "nothing written: no error to show" in texts
    written = [t.get_text() for a in written_figure(stopped, mission, board, summary).axes for t in a.texts]
    assert "nothing written" in written
