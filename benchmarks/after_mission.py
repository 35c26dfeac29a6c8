"""What the user waits for after the mission: stopping, merging the taps, the report, against the
mission's own wall time. Not a test.

    .venv/bin/python benchmarks/after_mission.py [--quick] [-n 2] [--baseline /work/main]

(a) launches: ``genomz launch deploy/blackboard.toml --json`` N times (default 2; ``--quick`` 1),
    each in a namespace of its own; its ``timings_s``: mission, stop, merge, report, and
    after the mission (stop to the end of the merge and the report) over the mission's wall time.
    With ``--baseline TREE`` (a checkout of an older genomz, e.g. a worktree of main), the same
    launch from that tree, interleaved (new, old, new, old...): its merge then its report, in
    sequence.
(b) the post phase alone, on the taps of (a)'s first run (remade from its ``session.mcap``, one
    tap a component and the launcher's for the clock), wall and CPU (the process and its
    children), interleaved, each 3 times (``--quick`` 1): the launcher's way (the merge in a
    child process, the report from the taps meanwhile) against the sequential way (the merge,
    then the report from ``session.mcap``; with ``--baseline``, that tree's code).

Prints one table; its last line is one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

DEPLOYMENT = "deploy/blackboard.toml"
LAUNCH_TIMEOUT_S = 600.0


def launch(tree: Path, run_dir: Path, label: str) -> dict:
    """One launch from ``tree``; its timings (s) and post-mission share."""
    ns = f"after_{label}_{os.getpid()}_{time.monotonic_ns() % 10**9}"
    done = subprocess.run([sys.executable, "-m", "genomz.cli", "launch", DEPLOYMENT, "--run-dir", str(run_dir),
                           "--json", "--set", f"namespace={ns}"], cwd=tree, env=tree_env(tree),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=LAUNCH_TIMEOUT_S)
    try:
        result = json.loads(done.stdout)
    except ValueError:
        raise SystemExit(f"{label}: launch said no JSON (exit {done.returncode}): {done.stderr[-2000:]}") from None
    t = result["timings_s"]
    after_s = t.get("after_mission", t.get("stop", 0.0) + t.get("merge", 0.0) + t.get("report", 0.0))
    return {"tree": label, "exit": result["exit_code"], "summary_hash": summary_hash(run_dir / "summary.json"),
            "start_s": t.get("start"), "mission_s": t.get("mission"), "stop_s": t.get("stop"),
            "merge_s": t.get("merge"), "report_s": t.get("report"), "after_s": after_s,
            "after_over_mission": after_s / t["mission"] if t.get("mission") else None,
            "after_cpu_s": result.get("after_mission_cpu_s")}


def summary_hash(path: Path) -> str | None:
    """The mission's outcome in 10 hex digits: ``summary.json`` but its wall times."""
    if not path.exists():
        return None
    summary = {k: v for k, v in json.loads(path.read_text()).items() if k not in ("wall_time_s", "wall_over_sim")}
    return hashlib.sha256(json.dumps(summary, sort_keys=True).encode()).hexdigest()[:10]


def tree_env(tree: Path) -> dict[str, str]:
    """Imports from ``tree`` first (its genomz, codels, components)."""
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")])}


def remake_taps(session: Path, folder: Path) -> list[Path]:
    """The taps a run would have left: one per component (its ports and traces), the launcher's
    (the clock's ticks), as :mod:`genomz.record.tap` writes them."""
    import msgpack

    from genomz.record.reader import RecordingReader

    files: dict[str, object] = {}
    for m in RecordingReader(session).messages():
        part = m.topic.split("/")[1]
        name = "launcher" if part.startswith("@") else part
        if name not in files:
            files[name] = open(folder / f"{name}.tap", "wb")
        files[name].write(msgpack.packb(["sample", m.topic, m.message.log_time, bytes(m.message.data)],
                                        use_bin_type=True))
    for f in files.values():
        f.close()
    return sorted(folder.glob("*.tap"))


def post_phase(tree: Path, mode: str, run_dir: Path) -> dict:
    """``mode`` (concurrent, sequential) on a copy of ``run_dir``, in a process started from
    ``tree``: its wall and CPU (s), its own and its children's."""
    work = Path(tempfile.mkdtemp(prefix="after_", dir=run_dir.parent))
    try:
        for p in run_dir.iterdir():
            if p.suffix in (".tap", ".toml", ".json"):
                shutil.copy(p, work / p.name)
        done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--post-phase", mode, str(work)],
                              cwd=tree, env=tree_env(tree), capture_output=True, text=True, timeout=LAUNCH_TIMEOUT_S)
        if done.returncode != 0:
            raise SystemExit(f"post phase {mode} from {tree} failed: {done.stderr[-2000:]}")
        return json.loads(done.stdout.splitlines()[-1])
    finally:
        shutil.rmtree(work, ignore_errors=True)


def run_post_phase(mode: str, run_dir: Path) -> None:
    """In the child of :func:`post_phase`: the launcher's post phase on ``run_dir``'s taps."""
    import contextlib
    import importlib
    import io

    from genomz.deploy import load
    from genomz.record.merge import merge_taps

    launched = json.loads((run_dir / "launch.json").read_text())
    d = dataclasses.replace(load(run_dir / "deployment.toml"), namespace=launched["namespace"])  # its --set
    outcome = launched["mission"]
    taps = sorted(run_dir.glob("*.tap"))
    report = importlib.import_module(d.report).report
    started, cpu = time.monotonic(), _cpu_s()
    with contextlib.redirect_stdout(io.StringIO()):
        if mode == "sequential":
            merge_taps(taps, run_dir / "session.mcap", d.namespace)
            report(run_dir, d, outcome)
        else:
            from genomz.record.merge import TapSamples
            from genomz.record.merge_job import MergeJob

            job = MergeJob(taps, run_dir / "session.mcap", d.namespace, [], {}, "")
            report(run_dir, d, outcome, recorded=TapSamples(taps))
            job.wait()
    print(json.dumps({"wall_s": time.monotonic() - started, "cpu_s": _cpu_s() - cpu}))


def _cpu_s() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _median(rows: list[dict], key: str) -> float | None:
    values = [r[key] for r in rows if r.get(key) is not None]
    return statistics.median(values) if values else None


def _cell(x: float | None, percent: bool = False) -> str:
    if x is None:
        return "-"
    return f"{100 * x:.1f} %" if percent else f"{x:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="1 launch each, the post phase once each")
    ap.add_argument("-n", type=int, default=2, help="launches of each tree (default 2)")
    ap.add_argument("--baseline", type=Path, help="a checkout of an older genomz, launched interleaved")
    ap.add_argument("--post-phase", nargs=2, metavar=("MODE", "RUN_DIR"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.post_phase:  # genomz from the tree it was started in (PYTHONPATH)
        run_post_phase(args.post_phase[0], Path(args.post_phase[1]))
        return
    sys.path.insert(0, str(ROOT))
    n, repeats = (1, 1) if args.quick else (args.n, 3)
    trees = [("new", ROOT)] + ([("old", args.baseline.resolve())] if args.baseline else [])
    folder = Path(tempfile.mkdtemp(prefix="after_mission_"))
    launches = []
    for i in range(n):
        for label, tree in trees:
            launches.append(launch(tree, folder / f"{label}{i}", label))
            print(f"  {label} {i}: {launches[-1]}", file=sys.stderr, flush=True)
    taps_dir = folder / "taps"
    taps_dir.mkdir()
    remake_taps(folder / "new0" / "session.mcap", taps_dir)
    for name in ("deployment.toml", "launch.json"):
        shutil.copy(folder / "new0" / name, taps_dir / name)
    old_tree = args.baseline.resolve() if args.baseline else ROOT
    posts: dict[str, list[dict]] = {"concurrent": [], "sequential": []}
    for _ in range(repeats):
        posts["concurrent"].append(post_phase(ROOT, "concurrent", taps_dir))
        posts["sequential"].append(post_phase(old_tree, "sequential", taps_dir))
    shutil.rmtree(folder, ignore_errors=True)

    print("after the mission (s; last column: stop + merge + report, as the user waits, over the mission)")
    print(f"{'launch':<8}{'exit':>5}{'summary':>12}{'mission':>9}{'stop':>7}{'merge':>7}{'report':>8}{'after':>7}{'after/mission':>15}{'after CPU':>11}")
    for r in launches:
        print(f"{r['tree']:<8}{r['exit']:>5}{r['summary_hash'] or '-':>12}{_cell(r['mission_s']):>9}{_cell(r['stop_s']):>7}{_cell(r['merge_s']):>7}"
              f"{_cell(r['report_s']):>8}{_cell(r['after_s']):>7}{_cell(r['after_over_mission'], True):>15}{_cell(r['after_cpu_s']):>11}")
    medians = {}
    for label, _ in trees:
        rows = [r for r in launches if r["tree"] == label]
        medians[label] = {k: _median(rows, k) for k in ("mission_s", "stop_s", "merge_s", "report_s", "after_s",
                                                          "after_over_mission", "after_cpu_s")}
        m = medians[label]
        print(f"{'median ' + label:<25}{_cell(m['mission_s']):>9}{_cell(m['stop_s']):>7}{_cell(m['merge_s']):>7}"
              f"{_cell(m['report_s']):>8}{_cell(m['after_s']):>7}{_cell(m['after_over_mission'], True):>15}{_cell(m['after_cpu_s']):>11}")
    post = {mode: {"wall_s": _median(rows, "wall_s"), "cpu_s": _median(rows, "cpu_s")} for mode, rows in posts.items()}
    ratio = {k: post["concurrent"][k] / post["sequential"][k] for k in ("wall_s", "cpu_s")}
    print(f"post phase alone, medians of {repeats} (taps of new0): merge in a child + report from the taps "
          f"{post['concurrent']['wall_s']:.2f} s wall / {post['concurrent']['cpu_s']:.2f} s CPU; "
          f"merge then report from session.mcap ({'baseline tree' if args.baseline else 'this tree'}) "
          f"{post['sequential']['wall_s']:.2f} s wall / {post['sequential']['cpu_s']:.2f} s CPU; "
          f"ratio {ratio['wall_s']:.2f} wall, {ratio['cpu_s']:.2f} CPU")
    print(json.dumps({"launches": launches, "medians": medians, "post_phase": post, "post_phase_runs": posts, "post_phase_ratio": ratio,
                      "post_phase_repeats": repeats, "baseline": str(args.baseline) if args.baseline else None}))


if __name__ == "__main__":
    main()
