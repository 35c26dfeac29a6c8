"""The mission "Go to the blackboard and write" on the twin, measured. Not a test.

    .venv/bin/python benchmarks/mission.py [--runs 50] [--message LAAS] [--parts nominal,mc,anomalies,ablation,cores]
                                           [--out DIR [--resume]]

A Monte Carlo series takes about a minute and a half per run here; one cut short is continued
with the same ``--out`` and ``--resume`` (the runs already there are kept: in lockstep a draw's
run is the same every time).

Each run is ``genomz launch deploy/blackboard.toml`` with ``--set`` overrides, in its own folder
under ``--out``; its ``summary.json`` gives the figures (h2bis/report/figures.py).

(a) nominal: the default deployment.
(b) Monte Carlo: the true board off the believed one by up to +-5 cm (x, y) and +-5 degrees,
    its stiffness 3e3-1e4 N/m (the estimate stays 1e4), force noise sigma 0.2 N, the
    locomotion's wheel radius off by up to +-1 % (uniform draws, one seed per run).
(c) anomalies: a board 30 cm farther than believed, an approach 5x too fast, a contact at 2x the
    planned speed, the arm killed mid-mission; and, beyond those, a board 8 cm
    closer than believed (beyond the +-5 cm the plan allows: hit while moving).
(d) redundancy ablation: each potential off in the modes that climb it (a mission file
    variant), against all on, with its own metric: the manipulability (minimum after the first
    move: the configuration the move leaves for the contacts and the writing), the impact peak
    (mean over the contacts of the force's peak in the first 50 ms), the board distance (minimum
    while writing). The impact potential has a second metric, the impulse of the paper's model
    [19] at each contact, ``v / (n^T C n)`` (N·s, restitution 0) with the measured contact speed
    and configuration: the twin's joints are velocity-servoed constraints, rigid at these
    forces, so its measured peak is the board's c v + k v T and does not see the arm's inertia.
(e) cores (not in the default parts): the nominal mission with the whole deployment confined to
    1, 2, ... of this machine's cores (``sched_setaffinity``, inherited by every process), and
    on all of them with and without the deployment's ``[cpus]`` placement, with each process's
    threads kept together where the placement splits them into tasks and others, and with the
    CPUs left free to idle (the deployment keeps them out of idle states, ``clock.cpu_latency_us
    = 0``, when run as root): wall time over
    simulated time, CPU over simulated time, and the speed-up over one core, i.e. how far the
    wall time is bound by the CPU and what pinning gains; and whether each run's figures are
    those of the pinned run (lockstep: they must be).

Prints one table; its last line is one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DEPLOYMENT = ROOT / "deploy" / "blackboard.toml"
MISSION = ROOT / "deploy" / "missions" / "blackboard.toml"
BELIEVED = (2.0, 0.0, 0.0)
CORES = len(os.sched_getaffinity(0))
POTENTIALS = {"manipulability": ("MOVE", "TRAVEL"), "impact": ("PREPARE", "PUT_DOWN"),
              "board_distance": ("PRESS", "WRITE")}
ABLATION_METRICS = {"manipulability": [("min_manipulability_after_move", "higher")],
                    "impact": [("impact_peak_n", "lower"), ("impact_impulse_model_n_s", "lower")],
                    "board_distance": [("min_board_distance_writing_m", "higher")]}


def launch(folder: Path, name: str, overrides: list[str], kill: tuple[str, float] | None = None,
           cpus: set[int] | None = None) -> dict:
    """One launch; its summary (plus exit code and launcher wall time). ``cpus``: the cores the
    launcher and every process it starts may run on (default: all of this process's)."""
    run_dir = folder / name
    command = [sys.executable, "-m", "genomz.cli", "launch", str(DEPLOYMENT), "--run-dir", str(run_dir),
               "--set", f"namespace=bench_{os.getpid()}_{name}"] + [a for o in overrides for a in ("--set", o)]
    started = time.monotonic()
    with open(folder / f"{name}.out", "w") as out:
        proc = subprocess.Popen(command, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT,
                                preexec_fn=None if cpus is None else lambda: os.sched_setaffinity(0, cpus))
        try:
            if kill is not None:
                _kill_later(proc, run_dir, folder / f"{name}.out", *kill)
            code = proc.wait(1800)
        except BaseException:
            proc.send_signal(signal.SIGTERM)  # the launcher stops everything it started
            proc.wait(60)
            raise
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        summary = {"outcome": "no summary", "reason": (folder / f"{name}.out").read_text()[-500:]}
    summary["exit_code"], summary["launch_wall_s"] = code, round(time.monotonic() - started, 1)
    summary.update(cpu_figures(run_dir, summary.get("sim_time_s")))
    contacts = summary.get("contacts") or []
    if contacts and all(c.get("impact_potential") for c in contacts):
        summary["impact_impulse_model_n_s"] = round(
            statistics.mean(c["speed_mps"] / c["impact_potential"] for c in contacts), 5)
    return summary


def cpu_figures(run_dir: Path, sim_time_s: float | None) -> dict:
    """The CPU the run's processes used while the clock ran (launch.json), per process and in
    all over the simulated time: the cores the deployment needs to keep up with real time. On
    ``CORES`` cores the wall time cannot be under ``cpu_over_sim / CORES`` of the simulated."""
    try:
        cpu = json.loads((run_dir / "launch.json").read_text())["cpu_while_running"]["cpu_s"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    if not sim_time_s or any(v is None for v in cpu.values()):
        return {"cpu_s": cpu}
    return {"cpu_s": cpu, "cpu_over_sim": round(sum(cpu.values()) / sim_time_s, 3)}


def _kill_later(proc: subprocess.Popen, run_dir: Path, log: Path, process: str, after_s: float) -> None:
    """SIGKILL ``process`` (by the pid in status.json) ``after_s`` after the mission began."""
    end = time.monotonic() + 300
    while "mission: " not in log.read_text():
        if proc.poll() is not None or time.monotonic() > end:
            return
        time.sleep(0.2)
    time.sleep(after_s)
    pid = json.loads((run_dir / "status.json").read_text())[process]["pid"]
    os.kill(pid, signal.SIGKILL)


def message_args(message: str) -> list[str]:
    return [f"mission.args.message={message}"]


# -- (b) Monte Carlo ----------------------------------------------------------------------------------
def monte_carlo_overrides(i: int, seed: int) -> tuple[list[str], dict]:
    rng = np.random.default_rng(seed + i)
    dx, dy = rng.uniform(-0.05, 0.05, 2)
    dyaw = rng.uniform(-np.radians(5.0), np.radians(5.0))
    stiffness = rng.uniform(3e3, 1e4)
    radius_error = rng.uniform(-0.01, 0.01)
    draw = {"board_dx_m": round(float(dx), 4), "board_dy_m": round(float(dy), 4),
            "board_dyaw_deg": round(float(np.degrees(dyaw)), 2), "stiffness_n_per_m": round(float(stiffness)),
            "wheel_radius_error": round(float(radius_error), 4)}
    pose = [float(BELIEVED[0] + dx), float(BELIEVED[1] + dy), float(BELIEVED[2] + dyaw)]
    return [f"component.twin.params.board_pose={json.dumps([round(v, 5) for v in pose])}",
            f"mission.args.board={json.dumps(list(BELIEVED))}",
            f"component.twin.drivers.world.board.stiffness_n_per_m={stiffness:.1f}",
            "component.twin.drivers.world.force_sensor.force_noise_std_n=0.2",
            f"component.twin.drivers.world.seed={seed + i}",
            f"component.locomotion.params.wheel_radius_m={0.1 * (1 + radius_error):.6f}"], draw


def monte_carlo(folder: Path, runs: int, seed: int, message: str, resume: bool = False) -> dict:
    """``resume``: a run whose folder already holds a summary is not launched again, its summary
    is taken (same seed and message: lockstep makes each draw's run the same every time)."""
    rows = []
    for i in range(runs):
        overrides, draw = monte_carlo_overrides(i, seed)
        kept = folder / f"mc{i:02d}" / "summary.json"
        reuse = resume and kept.exists()
        s = json.loads(kept.read_text()) if reuse else launch(folder, f"mc{i:02d}", overrides + message_args(message))
        rows.append({**draw, **{k: s.get(k) for k in ("outcome", "reason", "peak_force_over_fstar", "force_rms_error_n",
                                                       "path_error_rms_mm", "path_error_max_mm", "wall_over_sim")}})
        print(f"  mc {i + 1}/{runs}{' (kept)' if reuse else ''}: {rows[-1]}", file=sys.stderr, flush=True)
    ok = [r for r in rows if r["outcome"] == "normal_stop"]

    def stats(key):
        values = [r[key] for r in ok if r.get(key) is not None]
        return {"median": round(statistics.median(values), 4), "max": round(max(values), 4)} if values else None
    return {"runs": runs, "message": message, "success_rate": round(len(ok) / runs, 3) if runs else None,
            "peak_force_over_fstar": stats("peak_force_over_fstar"), "force_rms_error_n": stats("force_rms_error_n"),
            "path_error_rms_mm": stats("path_error_rms_mm"), "path_error_max_mm": stats("path_error_max_mm"),
            "wall_over_sim": stats("wall_over_sim"),
            "failures": [r for r in rows if r["outcome"] != "normal_stop"], "draws": rows}


# -- (c) anomalies --------------------------------------------------------------------------------------
ANOMALIES = {
    "board 30 cm farther": (["component.twin.params.board_pose=[2.3,0.0,0.0]"], None),
    "approach 5x too fast": (["mission.args.approach_speed_scale=5.0"], None),
    "contact at 2x the planned speed": (["mission.args.approach_speed_scale=2.0"], None),
    "arm killed mid-mission": ([], ("arm", 3.0)),
    "board 8 cm closer (beyond the plan's bounds)": (["component.twin.params.board_pose=[1.92,0.0,0.0]"], None),
}


def anomalies(folder: Path, message: str) -> dict:
    out = {}
    for i, (name, (overrides, kill)) in enumerate(ANOMALIES.items()):
        s = launch(folder, f"anomaly{i}", overrides + message_args(message), kill)
        out[name] = {k: s.get(k) for k in ("outcome", "reason", "peak_force_over_fstar", "sim_time_s")}
        print(f"  anomaly {name}: {out[name]}", file=sys.stderr, flush=True)
    return out


# -- (d) ablation -----------------------------------------------------------------------------------------
def mission_without(potential: str, folder: Path) -> Path:
    """The mission file with ``potential``'s modes set to ``redundancy = "none"``."""
    lines, mode = [], None
    for line in MISSION.read_text().splitlines():
        if line.startswith("[mode."):
            mode = line[len("[mode."):-1]
        if mode in POTENTIALS[potential] and line.startswith("redundancy = "):
            line = 'redundancy = "none"'
        lines.append(line)
    path = folder / f"blackboard_without_{potential}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def ablation(folder: Path, message: str, baseline: dict) -> dict:
    out = {}
    for potential, metrics in ABLATION_METRICS.items():
        s = launch(folder, f"without_{potential}",
                   message_args(message) + [f"mission.args.mission_file={mission_without(potential, folder)}"])
        for metric, better in metrics:
            on, off = baseline.get(metric), s.get(metric)
            improves = None if on is None or off is None else (on > off if better == "higher" else on < off)
            out[f"{potential}: {metric}"] = {"better": better, "on": on, "off": off, "improves": improves,
                                             "outcome_off": s.get("outcome")}
            print(f"  ablation {potential}: {metric} {out[f'{potential}: {metric}']}", file=sys.stderr, flush=True)
    return out


# -- (e) cores ---------------------------------------------------------------------------------------------
FIGURES_OF_A_RUN = ("outcome", "peak_force_over_fstar", "force_rms_error_n", "path_error_rms_mm", "path_error_max_mm",
                    "min_manipulability", "min_board_distance_m", "contacts", "sim_time_s")


def cores(folder: Path, message: str, baseline: dict) -> dict:
    """The nominal on 1 .. CORES of the cores this process may use, and on all of them without
    the deployment's ``[cpus]`` placement, without its split of threads, or with the CPUs left
    to sleep (``baseline``: the deployment as it is, on all cores)."""
    allowed = sorted(os.sched_getaffinity(0))
    runs = {}
    for n in range(1, len(allowed)):
        runs[f"{n} core{'s' if n > 1 else ''}"] = launch(folder, f"cores{n}", message_args(message),
                                                         cpus=set(allowed[:n]))
    runs[f"{len(allowed)} cores, nothing pinned"] = launch(folder, "cores_unpinned", message_args(message) + ["cpus={}"])
    together = unsplit(len(allowed))
    if together:
        runs[f"{len(allowed)} cores, pinned, each process's threads together"] = launch(
            folder, "cores_together", message_args(message) + together)
    runs[f"{len(allowed)} cores, pinned, CPUs left to sleep"] = launch(
        folder, "cores_asleep", message_args(message) + ["clock.cpu_latency_us=null"])
    runs[f"{len(allowed)} cores, pinned as [cpus] says"] = baseline
    one = runs["1 core"].get("wall_time_s") if len(allowed) > 1 else baseline.get("wall_time_s")
    return {label: {"wall_over_sim": s.get("wall_over_sim"), "cpu_over_sim": s.get("cpu_over_sim"),
                    "speed_up_over_one_core": round(one / s["wall_time_s"], 2) if one and s.get("wall_time_s") else None,
                    "same_figures_as_pinned": all(s.get(k) == baseline.get(k) for k in FIGURES_OF_A_RUN)}
            for label, s in runs.items()}


def unsplit(count: int) -> list[str]:
    """``--set`` overrides that keep every thread of a process on its tasks' cores, for the
    processes the deployment's placement for ``count`` cores splits (none: an empty list)."""
    from genomz.deploy.model import load
    return [f"cpus.{count}.{name}=[{','.join(map(str, c.tasks))}]"
            for name, c in load(DEPLOYMENT).cpus.get(count, {}).items() if c.split]


# -- the table ----------------------------------------------------------------------------------------------
def table(results: dict) -> str:
    rows = [("part", "figure", "value", "goal")]
    n = results.get("nominal")
    if n:
        rows += [("nominal", "outcome", n["outcome"], "normal_stop"),
                 ("nominal", "peak force / f*", n["peak_force_over_fstar"], "<= 1.3"),
                 ("nominal", "force RMS error / f*", n["force_rms_error_over_fstar"], "<= 0.1"),
                 ("nominal", "path error RMS / max (mm)", f"{n['path_error_rms_mm']} / {n['path_error_max_mm']}", "RMS <= 2"),
                 ("nominal", "sim / wall time (s)", f"{n['sim_time_s']} / {n['wall_time_s']}", "wall <= sim / 3"),
                 ("nominal", f"CPU of all processes / sim time (cores: {CORES})", n.get("cpu_over_sim", "-"),
                  f"<= {CORES / 3:.2f} for wall <= sim / 3"),
                 ("nominal", "  of which, by process", _by_process(n), ""),
                 ("nominal", "min manipulability, board distance (m)",
                  f"{n['min_manipulability']}, {n['min_board_distance_m']}", "")]
    mc = results.get("monte_carlo")
    if mc:
        rows += [("monte carlo", f"success ({mc['runs']} runs, {mc['message']})", mc["success_rate"], ">= 0.95"),
                 ("monte carlo", "peak force / f* (median, max)", _pair(mc["peak_force_over_fstar"]), ""),
                 ("monte carlo", "force RMS error N (median, max)", _pair(mc["force_rms_error_n"]), ""),
                 ("monte carlo", "path error RMS mm (median, max)", _pair(mc["path_error_rms_mm"]), "")]
    for name, a in (results.get("anomalies") or {}).items():
        rows.append(("anomaly", name, f"{a['outcome']}, peak {a['peak_force_over_fstar']} f*: {a['reason']}",
                     "premature_stop, <= 3 f*"))
    for name, a in (results.get("ablation") or {}).items():
        rows.append(("ablation", name, f"on {a['on']} / off {a['off']}",
                     f"{a['better']} with it: {'yes' if a['improves'] else 'no'}"))
    for label, c in (results.get("cores") or {}).items():
        rows.append(("cores", f"{label}: wall / sim, CPU / sim",
                     f"{c['wall_over_sim']}, {c['cpu_over_sim']}: {c['speed_up_over_one_core']} x one core's speed"
                     f"{'' if c['same_figures_as_pinned'] else ' (figures differ!)'}", "wall <= sim / 3"))
    widths = [min(max(len(str(r[i])) for r in rows), 110) for i in range(4)]
    return "\n".join("  ".join(str(c)[:110].ljust(w) for c, w in zip(r, widths)) for r in rows)


def _by_process(n: dict) -> str:
    if "cpu_over_sim" not in n:  # cpu_figures found no complete CPU figures
        return "-"
    return ", ".join(f"{k} {v / n['sim_time_s']:.2f}" for k, v in sorted(n["cpu_s"].items(), key=lambda kv: -kv[1]))


def _pair(stats: dict | None) -> str:
    return "-" if not stats else f"{stats['median']}, {stats['max']}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=50, help="Monte Carlo runs")
    parser.add_argument("--message", default="LAAS")
    parser.add_argument("--mc-message", default=None, help="message of the Monte Carlo runs (default --message)")
    parser.add_argument("--anomaly-message", default="L", help="message of the anomaly runs")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--parts", default="nominal,mc,anomalies,ablation")
    parser.add_argument("--out", default=None, help="folder of the runs (default: a temporary one, kept)")
    parser.add_argument("--resume", action="store_true",
                        help="Monte Carlo: keep the runs --out already holds, launch the others")
    args = parser.parse_args()
    parts = set(args.parts.split(","))
    folder = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_mission_"))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"runs in {folder}", file=sys.stderr, flush=True)
    results: dict = {"folder": str(folder)}
    if parts & {"nominal", "ablation", "cores"}:
        results["nominal"] = launch(folder, "nominal", message_args(args.message))
        results["nominal"].pop("transitions", None)
    if "mc" in parts:
        results["monte_carlo"] = monte_carlo(folder, args.runs, args.seed, args.mc_message or args.message,
                                              resume=args.resume)
    if "anomalies" in parts:
        results["anomalies"] = anomalies(folder, args.anomaly_message)
    if "ablation" in parts:
        results["ablation"] = ablation(folder, args.message, results["nominal"])
    if "cores" in parts:
        results["cores"] = cores(folder, args.message, results["nominal"])
    print(table(results))
    print(json.dumps(results, default=str))


if __name__ == "__main__":
    main()
