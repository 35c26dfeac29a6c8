"""One CLI: --json on every verb and errors as one JSON object, --version, the namespace chosen
or not (``args.ns_explicit``), ``list --all``, ``doc COMP/PORT``, whole port types, the shell
from a pipe, ``bw``, ``echo --csv``/``--timestamps``, ``hz``/``run``/``abort`` as JSON, and
bash/zsh completion (argcomplete's protocol); subprocesses against a demo hosted in another
process."""

from __future__ import annotations

import argparse
import io
import json
import os
import signal
import subprocess
import sys
import types
from pathlib import Path

import pytest

import genomz
from genomz import cli
from genomz.cli.bandwidth import BandwidthMeter, bandwidth_line
from genomz.cli.render import wrap_type
from genomz.cli.shell import Shell
from genomz.procs import stop_processes
from genomz.transport import DEFAULT_NS
from tests.genomz.cli.cli_support import genomz_cmd
from tests.support import DEMO, ROOT, hosted, unique_ns

NS = unique_ns("test_one_cli")
NOBODY = unique_ns("test_one_cli_nobody")


def run(*args: str, **kwargs) -> subprocess.CompletedProcess:
    return genomz_cmd(*args, "--ns", NS, **kwargs)


def verbs(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices


def required_words(p: argparse.ArgumentParser) -> list[str]:
    """Words that fill a verb's required arguments and options (choices: the first one)."""
    words = []
    for a in p._actions:
        if a.option_strings and not a.required:
            continue
        n = 1 if a.nargs in (None, "+") else a.nargs if isinstance(a.nargs, int) else 0
        words += a.option_strings[:1] + [str(a.choices[0]) if a.choices else "1"] * n
    return words


# -- --json on every verb, errors as one JSON object -----------------------------------------

def test_every_verb_of_every_verb_module_takes_json():
    parser = cli.build_parser()
    assert len(verbs(parser)) >= 19
    for verb, p in verbs(parser).items():
        args = cli.parse_command(parser, [verb, *required_words(p), "--json"])
        assert args.verb == verb and args.json is True, verb
        assert cli.parse_command(parser, [verb, *required_words(p)]).json is False, verb


def test_a_verb_module_added_later_gets_json_too_and_its_errors_as_json(monkeypatch):
    extra = types.ModuleType("extra_verbs_for_test")
    exec("def add_verbs(sub):\n"
         "    sub.add_parser('extra').set_defaults(func=lambda args: args.parser.error('bad thing'))\n", extra.__dict__)
    monkeypatch.setattr(cli, "VERB_MODULES", [extra])
    args = cli.parse_command(cli.build_parser(), ["extra", "--json"])
    assert args.json is True
    err = io.StringIO()
    assert cli.dispatch(args, cli.Console(out=io.StringIO(), err=err)) == 2
    assert json.loads(err.getvalue()) == {"verb": "extra", "error": "bad thing"}


@pytest.mark.parametrize("args, verb, message", [
    (["list", "--bogus"], "list", "unrecognized arguments: --bogus"),
    (["hz"], "hz", "the following arguments are required: COMP/PORT"),
    (["abort", "demo", "x"], "abort", "argument ID: invalid int value: 'x'"),
    (["--ns", "x", "nosuchverb"], "genomz", "argument VERB: invalid choice: 'nosuchverb'"),
])
def test_usage_errors_are_one_json_object_with_json_else_usage_text(args, verb, message):
    r = genomz_cmd(*args, "--json")
    assert r.returncode == 2 and r.stdout == ""
    assert json.loads(r.stderr) == {"verb": verb, "error": json.loads(r.stderr)["error"]}
    assert message in json.loads(r.stderr)["error"] and len(r.stderr.splitlines()) == 1
    plain = genomz_cmd(*args)
    assert plain.returncode == 2 and plain.stderr.startswith("usage: genomz") and message in plain.stderr


@pytest.mark.parametrize("args, message", [
    (["pub", "*/X", "1"], "'*' is not a component name: it has '*'"),
    (["echo", "**/Mobile", "--once"], "'**' is not a component name: it has '*'"),
    (["hz", "$*/Mobile"], "'$*' is not a component name: it has '$' '*'"),
    (["bw", "de?mo/Mobile"], "'de?mo' is not a component name: it has '?'"),
    (["call", "demo#1.Stop"], "'demo#1' is not a component name: it has '#'"),
    (["call", "a/b.Stop"], "'a/b' is not a component name: it has '/'"),
    (["doc", "*"], "'*' is not a component name"),
    (["doc", "demo.Set*"], "'Set*' is not a service name"),
    (["abort", "**", "1"], "'**' is not a component name"),
    (["echo", "demo//Mobile"], "'/Mobile' is not a port name: it has '/'"),
    (["pub", "demo/*", "1"], "'*' is not a port name"),
])
def test_a_name_with_wildcards_is_refused_as_a_usage_error_before_anything_is_asked(args, message):
    """A verb acts on one component: a key-expression pattern as its name is no name."""
    r = genomz_cmd(*args, "--ns", NOBODY, "--timeout", "0.3")
    assert r.returncode == 2 and r.stdout == "", r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()] and message in r.stderr and "Traceback" not in r.stderr


def test_errors_of_verbs_are_one_json_object_with_json(demo):
    r = run("echo", "demo/Mobil", "--once", "--json")
    assert r.returncode == 2 and r.stdout == ""
    assert json.loads(r.stderr) == {"verb": "echo", "error": "demo has no port 'Mobil'; did you mean Mobile? "
                                                             "(ports: Mobile, genom_state)"}
    r = genomz_cmd("list", "--ns", NOBODY, "--timeout", "0.3", "--json")
    assert r.returncode == 3 and json.loads(r.stderr)["verb"] == "list"
    assert "not running, or access denied" in json.loads(r.stderr)["error"]
    r = run("call", "demo.GotoPosition", "position=x", "--json")
    assert r.returncode == 2 and json.loads(r.stderr)["error"].startswith("demo.GotoPosition: ")
    r = run("doc", "demo.Nope", "--json")
    assert r.returncode == 2 and json.loads(r.stderr)["verb"] == "doc"
    r = run("abort", "demo", "987654", "--json")
    assert r.returncode == 2 and "demo has no activity 987654" in json.loads(r.stderr)["error"]
    r = genomz_cmd("run", "components/nope.py", "--json", "--ns", NOBODY)
    assert r.returncode == 2 and json.loads(r.stderr)["verb"] == "run"


def test_version_says_the_package_version():
    r = genomz_cmd("--version")
    assert (r.returncode, r.stdout) == (0, f"genomz {genomz.__version__}\n")


# -- the namespace: chosen or not ----------------------------------------------------------

def test_ns_explicit_when_ns_is_given_before_or_after_the_verb_or_by_the_environment(monkeypatch):
    monkeypatch.delenv("GENOMZ_NS", raising=False)
    parser = cli.build_parser()
    assert cli.parse_command(parser, ["list"]).ns_explicit is False
    assert cli.parse_command(parser, ["list"]).ns == DEFAULT_NS == "genomz"
    for argv in (["--ns", "eco2", "list"], ["list", "--ns", "eco2"], ["launch", "f.toml", "--ns", "eco2"],
                 ["replay", "f.mcap", "--ns", "eco2"]):
        args = cli.parse_command(parser, argv)
        assert (args.ns, args.ns_explicit) == ("eco2", True), argv
    monkeypatch.setenv("GENOMZ_NS", "eco3")
    args = cli.parse_command(parser, ["launch", "f.toml"])
    assert (args.ns, args.ns_explicit) == ("eco3", True)


def test_the_shell_started_with_ns_runs_its_lines_in_it_as_chosen(monkeypatch, capsys):
    """``launch`` inside ``genomz shell --ns eco2`` gets ns eco2, explicit (a verb that records its args here)."""
    monkeypatch.delenv("GENOMZ_NS", raising=False)
    seen = []
    recorder = types.ModuleType("recorder_verbs_for_test")
    recorder.seen = seen
    exec("def add_verbs(sub):\n"
         "    p = sub.add_parser('launch')\n"
         "    p.add_argument('file')\n"
         "    p.set_defaults(func=lambda args: seen.append((args.ns, args.ns_explicit)) or 0)\n", recorder.__dict__)
    monkeypatch.setattr(cli, "VERB_MODULES", [recorder, cli.shell])
    args = cli.parse_command(cli.build_parser(), ["shell", "--ns", "eco2"])
    shell = Shell(args.parser, args.ns, args.ns_explicit)
    plain = Shell(cli.build_parser())
    try:
        assert shell.run_line("launch deploy/x.toml") == 0
        assert shell.run_line("launch deploy/x.toml --ns other") == 0
        assert plain.run_line("launch deploy/x.toml") == 0
    finally:
        shell.close()
        plain.close()
    assert seen == [("eco2", True), ("other", True), (DEFAULT_NS, False)]


# -- list --all, doc COMP/PORT, whole types ---------------------------------------------------

def test_list_all_shows_the_namespaces_in_use_with_their_components(demo):
    other = unique_ns("test_one_cli_other")
    with hosted("tests/fixtures/components/port_echo.py", "echo", other):
        r = genomz_cmd("list", "--all", "--json")
        assert r.returncode == 0, r.stderr
        found = {e["ns"]: e["components"] for e in json.loads(r.stdout)}
        assert found[NS] == ["demo"] and found[other] == ["echo"]
        text = genomz_cmd("list", "--all").stdout.splitlines()
        assert any(line.split() == [NS, "demo"] for line in text), text
        assert any(line.split() == [other, "echo"] for line in text), text


def test_doc_of_a_port_has_direction_type_and_fields_with_units(demo):
    r = run("doc", "demo/Mobile")
    assert r.returncode == 0, r.stderr
    lines = [" ".join(line.split()) for line in r.stdout.splitlines()]
    assert lines[0] == "demo/Mobile out port"
    assert "{position: float, speed: float}" in lines
    assert "position float m" in lines and "speed float m/s" in lines
    j = json.loads(run("doc", "demo/Mobile", "--json").stdout)
    assert j["name"] == "Mobile" and j["direction"] == "out" and j["schema"]["properties"]["speed"]["description"] == "m/s"
    assert json.loads(run("doc", "demo.SetSpeed", "--json").stdout)["kind"] == "attribute"
    assert json.loads(run("doc", "demo", "--json").stdout)["digest"] == demo.interface.digest
    bad = run("doc", "demo/Mobil")
    assert bad.returncode == 2 and "demo has no port 'Mobil'; did you mean Mobile?" in bad.stderr


def test_list_and_doc_show_whole_port_types_wrapped_never_cut(demo):
    whole = next(p["type"] for p in demo.interface.raw["ports"] if p["name"] == "genom_state")
    assert len(whole) > 200
    listed = run("list")
    assert all(len(line) <= 100 for line in listed.stdout.splitlines())  # wrapped
    for r in (listed, run("doc", "demo"), run("doc", "demo/genom_state")):
        assert r.returncode == 0 and "..." not in r.stdout
        assert all(piece.strip() in r.stdout for piece in wrap_type(whole))  # every piece of it
    assert "".join(listed.stdout.split()).count("".join(whole.split())) == 1  # all of it, in order


# -- the shell from a pipe -----------------------------------------------------------------------

def test_the_shell_reads_a_pipe_without_prompt_nor_warning_and_exits_with_the_last_failure(still):
    listed = run("list").stdout
    r = run("shell", stdin="list\n\n# a comment\ndemo.GetSpeed\n")
    assert (r.returncode, r.stderr) == (0, "")
    assert r.stdout == listed + "speed: 1.0\n"
    r = run("shell", stdin="demo.Nope\nlist\n")
    assert r.returncode == 2 and r.stdout == listed and r.stderr.startswith("demo has no service 'Nope'")
    r = run("shell", "--json", stdin="demo.Nope\ndemo.GetSpeed\n")
    assert r.returncode == 2 and json.loads(r.stdout) == {"speed": 1.0}
    assert json.loads(r.stderr)["verb"] == "call"


# -- echo --csv and --timestamps, hz and abort as JSON ----------------------------------------

def test_echo_csv_has_a_header_from_the_schema_and_flattens_arrays(still):
    still.GotoPosition(position=0.5)
    r = run("echo", "demo/Mobile", "--once", "--csv")
    assert (r.returncode, r.stdout) == (0, "position,speed\n0.5,0.0\n")
    r = run("echo", "demo/Mobile", "--once", "--csv", "--timestamps")
    header, row = r.stdout.splitlines()
    assert header == "timestamp_s,seq,position,speed" and row.split(",")[2:] == ["0.5", "0.0"]
    assert float(row.split(",")[0]) > 0 and int(row.split(",")[1]) > 0
    r = run("echo", "demo/genom_state", "--once", "--csv", "--field", "tasks.0")
    assert r.stdout.splitlines()[0].startswith("name,period_s,cycles,last_s,")
    assert r.stdout.splitlines()[1].startswith("motion,0.01,")
    assert run("echo", "demo/Mobile", "--once", "--csv", "--json").returncode == 2


def test_echo_timestamps_give_each_value_its_timestamp_and_seq(still):
    still.GotoPosition(position=0.75)
    sample = still.port("Mobile").read()
    j = json.loads(run("echo", "demo/Mobile", "--once", "--json", "--timestamps").stdout)
    assert j == {"timestamp_s": sample.timestamp, "seq": sample.seq, "value": {"position": 0.75, "speed": 0.0}}
    text = run("echo", "demo/Mobile", "--once", "--timestamps").stdout
    assert text == f"t={sample.timestamp:.6f} seq={sample.seq}\nposition: 0.75\nspeed: 0.0\n---\n"


def test_hz_json_has_null_rate_without_samples_and_a_rate_with(still):
    r = run("hz", "demo/Mobile", "--duration", "0.5", "--json")
    assert r.returncode == 0 and json.loads(r.stdout.splitlines()[-1])["rate_hz"] is None
    still.SetSpeed(speed=0.1)
    still.MoveDistance(distance=5.0, wait=False)
    r = run("hz", "demo/Mobile", "--duration", "1.6", "--json")
    last = json.loads(r.stdout.splitlines()[-1])
    assert last["port"] == "demo/Mobile" and 50 < last["rate_hz"] < 150 and last["dropped"] == 0


def test_abort_json_says_what_happened(still):
    still.SetSpeed(speed=0.1)
    rq = still.GotoPosition(position=9.0, wait=False)
    r = run("abort", "demo", str(rq.id), "--json")
    assert r.returncode == 0 and json.loads(r.stdout) == {"id": rq.id, "status": "aborted", "was": "running",
                                                          "state": "main"}
    r = run("abort", "demo", str(rq.id), "--json")
    assert json.loads(r.stdout)["status"] == "ended"


# -- bw ------------------------------------------------------------------------------------------

def test_bandwidth_needs_three_messages_for_a_rate():
    meter = BandwidthMeter(window=10)
    assert bandwidth_line("a/b", meter.bandwidth()) == "a/b: no messages"
    meter.add(0.0, 100)
    meter.add(0.00001, 300)
    assert meter.bandwidth().bytes_per_s is None and bandwidth_line("a/b", meter.bandwidth()).startswith("a/b: -  ")
    meter.add(1.0, 200)
    bw = meter.bandwidth()
    assert bw.bytes_per_s == pytest.approx(500 / 1.0, rel=1e-3) and bw.mean_bytes == 200 and bw.max_bytes == 300
    assert bandwidth_line("a/b", bw) == "a/b: 500 B/s  mean 200 B  max 300 B  (window 3)"


def test_bw_measures_the_bytes_of_a_moving_point(still):
    still.SetSpeed(speed=0.1)
    still.MoveDistance(distance=5.0, wait=False)
    r = run("bw", "demo/Mobile", "--duration", "2.2", "--json")
    assert r.returncode == 0, r.stderr
    last = json.loads(r.stdout.splitlines()[-1])
    size = len(genomz.transport.pack_sample(1.0, 1, {"position": 0.123456, "speed": 0.1}))
    assert last["port"] == "demo/Mobile" and last["max_bytes"] <= size + 8 and last["mean_bytes"] > 10
    assert last["bytes_per_s"] == pytest.approx(100 * last["mean_bytes"], rel=0.5)  # 10 ms period
    text = run("bw", "demo/Mobile", "--duration", "1.2")
    assert text.returncode == 0 and text.stdout.startswith("demo/Mobile: ")
    assert run("bw", "demo/Mobil", "--duration", "1").returncode == 2


# -- run --json ------------------------------------------------------------------------------------

def test_run_json_prints_a_line_when_hosting_starts_and_one_when_it_stops():
    ns = unique_ns("test_run_json")
    proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "run", DEMO, "--ns", ns, "--json"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert json.loads(proc.stdout.readline()) == {"component": "demo", "ns": ns, "status": "running"}
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        stop_processes([proc], [(signal.SIGINT, 5.0), (signal.SIGKILL, 5.0)])
    assert proc.returncode == 0 and json.loads(out) == {"component": "demo", "ns": ns, "status": "stopped"}


def test_run_hosts_through_the_deployment_processes_run_plan_with_a_plan_of_one_component(monkeypatch):
    import genomz.process

    given = {}
    monkeypatch.setattr(genomz.process, "run_plan",
                        lambda plan, components, front: given.update(plan=plan, names=[c.name for c in components]) or 0)
    args = cli.parse_command(cli.build_parser(), ["run", DEMO, "--ns", "some_ns", "--priority", "7",
                                                  "--max-payload-bytes", "4096"])
    assert cli.dispatch(args, cli.Console(out=io.StringIO(), err=io.StringIO())) == 0
    plan = given["plan"]
    assert given["names"] == ["demo"] and (plan.name, plan.ns, plan.clock, plan.realtime_priority) == (
        "demo", "some_ns", "realtime", 7)
    assert [(c.spec, c.max_payload_bytes) for c in plan.components] == [(DEMO, 4096)]


def test_run_with_a_bad_priority_is_a_usage_error_before_anything_is_hosted():
    r = genomz_cmd("run", DEMO, "--ns", NOBODY, "--priority", "0")
    assert r.returncode == 2 and "--priority: expected a SCHED_FIFO priority in [1, 99], got 0" in r.stderr


# -- completion -----------------------------------------------------------------------------------

def complete(line: str, tmp_path: Path, ns: str | None = None) -> list[str]:
    """What bash would offer at the end of ``line``: argcomplete's protocol in a subprocess."""
    out = tmp_path / "completions"
    env = dict(os.environ, _ARGCOMPLETE="1", _ARGCOMPLETE_SHELL="bash", COMP_LINE=line, COMP_POINT=str(len(line)),
               _ARGCOMPLETE_STDOUT_FILENAME=str(out), _ARGCOMPLETE_IFS="\n")
    env.pop("GENOMZ_NS", None)
    if ns:
        env["GENOMZ_NS"] = ns
    r = subprocess.run([sys.executable, "-m", "genomz.cli"], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    return sorted(w.strip() for w in out.read_text().split("\n") if w.strip())


def test_completion_of_verbs_options_and_live_names(demo, tmp_path):
    assert complete("genomz ec", tmp_path) == ["echo"]
    assert {"pub", "bw", "completion"} <= set(complete("genomz ", tmp_path))
    assert "--csv" in complete("genomz echo --c", tmp_path)
    assert complete(f"genomz echo --ns {NS} demo/M", tmp_path) == ["demo/Mobile"]
    assert complete("genomz hz demo/", tmp_path, ns=NS) == ["demo/Mobile", "demo/genom_state"]
    assert "demo.GotoPosition" in complete(f"genomz call --ns {NS} demo.Go", tmp_path)
    assert complete(f"genomz abort --ns {NS} de", tmp_path) == ["demo"]
    assert {"demo", "demo/Mobile", "demo.SetSpeed"} <= set(complete(f"genomz doc --ns {NS} de", tmp_path))
    assert complete(f"genomz echo --ns {NOBODY} demo/M", tmp_path) == []  # nothing there: nothing, quickly


def test_completion_verb_prints_the_activation_script():
    for shell in ("bash", "zsh"):
        r = genomz_cmd("completion", shell)
        assert r.returncode == 0 and "_ARGCOMPLETE" in r.stdout and "genomz" in r.stdout
    assert genomz_cmd("completion", "fish").returncode == 2
