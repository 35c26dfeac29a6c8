"""After a blackboard deployment: ``summary.json``, ``mission.png`` and ``written.png`` in the
run folder, from its ``session.mcap``, and a summary table on the console.

The deployment's ``[report] module = "h2bis.report.report"`` runs :func:`report` once every
process stopped, from the taps while they merge (docs/deployment.md). The true board is the twin's (``board_pose`` parameter,
else its driver settings); ``f*`` and the mission file are the mission's arguments (or their
defaults).

Again from a run folder, without running the mission (its ``deployment.toml``, ``launch.json``
and ``session.mcap``)::

    python -m h2bis.report.report RUN_DIR
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from codels.supervisor.go_and_write import mission_path
from codels.supervisor.mission.automaton import load
from codels.supervisor.schemes import Board
from h2bis.board import twin_board
from h2bis.report.figures import summarize, writing_errors
from h2bis.report.plots import plot_mission, plot_written
from h2bis.report.session import Recorded, read_session, session_of

__all__ = ["report", "redraw", "true_board", "mission_arguments"]

DEFAULT_MISSION = "deploy/missions/blackboard.toml"


def true_board(deployment: Any) -> Board:
    """The board where the twin put it, as the schemes see a board."""
    board = twin_board(deployment)
    x, y, z = board.surface_center_m
    return Board.from_pose(x, y, board.yaw_rad, z)


def mission_arguments(deployment: Any) -> dict:
    return dict(deployment.mission.args) if deployment.mission is not None else {}


def report(run_dir: str | Path, deployment: Any, outcome: dict | None, recorded: Recorded | None = None) -> dict:
    """Write the run's figures and pictures; returns the summary. ``recorded``: the run's
    samples as the launcher has them (its taps, merging meanwhile); without it, the run
    folder's ``session.mcap``. Either gives the same ``summary.json``."""
    run_dir = Path(run_dir)
    args = mission_arguments(deployment)
    mission = load(mission_path(args.get("mission_file", DEFAULT_MISSION)))
    f_star = float(args.get("force_n", mission.parameters.get("force_n", 5.0)))
    board = true_board(deployment)
    session = (session_of(recorded, deployment.namespace) if recorded is not None
               else read_session(run_dir / "session.mcap"))  # the namespace it recorded
    errors = writing_errors(session, mission, board, f_star)  # once, for the figures and both pictures
    summary = summarize(session, mission, board, f_star, outcome, errors)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    if session.states:
        plot_mission(session, mission, board, summary, run_dir / "mission.png", errors)
        plot_written(session, mission, board, summary, run_dir / "written.png", errors)
    print(table(summary), file=sys.stdout, flush=True)
    return summary


def redraw(run_dir: str | Path) -> dict:
    """:func:`report` again on a run folder: the deployment it kept, the mission's outcome from
    its ``launch.json`` (the wall time included, so ``summary.json`` comes out the same)."""
    from genomz.deploy import load as load_deployment

    run_dir = Path(run_dir)
    launch = json.loads((run_dir / "launch.json").read_text()) if (run_dir / "launch.json").exists() else {}
    return report(run_dir, load_deployment(run_dir / "deployment.toml"), launch.get("mission"))


def table(summary: dict) -> str:
    """The console's summary: outcome, times, the figures and the goals."""
    rows = [("outcome", summary["outcome"] + (f": {summary['reason']}" if summary.get("reason") else ""))]
    if "sim_time_s" in summary:
        rows += [
            ("simulated / wall time", f"{summary['sim_time_s']:.1f} s / {summary['wall_time_s']:.1f} s "
                                      f"(wall = {summary['wall_over_sim']} x simulated)"),
            ("strokes written", f"{summary['strokes_written']} of {summary['strokes']}"),
            ("transitions in their window", f"{sum(t['in_window'] for t in summary['transitions'])} of "
                                            f"{len(summary['transitions'])}"),
            ("peak contact force", f"{summary['peak_force_over_fstar']:.2f} f* (over {len(summary['contacts'])} contacts)"),
            ("force RMS error writing", f"{summary['force_rms_error_n']:.3f} N = {summary['force_rms_error_over_fstar']:.3f} f*"),
            ("path error RMS / max", f"{summary['path_error_rms_mm']:.2f} / {summary['path_error_max_mm']:.2f} mm"),
            ("min manipulability", f"{summary['min_manipulability']}"),
            ("min board distance", f"{summary['min_board_distance_m']} m"),
        ]
        if summary["outcome"] == "normal_stop":  # the goals are the nominal mission's
            for name, goal in summary["goals"].items():
                rows.append((f"goal {name} <= {goal['max']}", "met" if goal["met"] else "NOT met"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k.ljust(width)}  {v}" for k, v in rows)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -m h2bis.report.report RUN_DIR")
    redraw(sys.argv[1])
