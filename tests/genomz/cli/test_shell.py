"""``genomz shell`` through a real pseudo-terminal, against a demo hosted in another process;
and its line handling and completion in-process against the same live component."""

from __future__ import annotations

import os
import sys

import pytest
from prompt_toolkit.completion import CompleteEvent
from prompt_toolkit.document import Document

from genomz.cli import UsageError, build_parser
from genomz.cli.completion import InterfaceCache, LiveCompleter
from genomz.cli.shell import Shell, history_path, to_argv, verb_options
from tests.genomz.cli.pty_terminal import Terminal
from tests.support import DEMO, ROOT, hosted, unique_ns

NS = unique_ns("test_shell")
VERBS = {"call", "list", "doc", "abort", "echo", "hz", "shell", "run"}


@pytest.fixture(scope="module")
def demo():
    with hosted(DEMO, "demo", NS) as (client, proxy, proc):
        yield client, proxy


@pytest.fixture
def shell(tmp_path):
    env = dict(os.environ, GENOMZ_HISTORY=str(tmp_path / "history"), PROMPT_TOOLKIT_NO_CPR="1", TERM="xterm")
    term = Terminal([sys.executable, "-m", "genomz.cli", "shell", "--ns", NS], env, str(ROOT))
    term.expect(f"{NS}>")
    yield term
    term.close()


def test_shell_completes_calls_stops_waiting_on_ctrl_c_and_leaves_on_ctrl_d(demo, shell, tmp_path):
    _, d = demo
    d.SetSpeed(speed=1.0)
    shell.send("demo.Got\t")
    shell.expect("oPosition")  # Tab completed the service name
    shell.send(" position=0.2\r")
    shell.expect(r"position: 0\.2\n")

    shell.send("demo.SetSpeed speed=0.1\r")
    shell.expect(r"done\n")
    shell.send("demo.GotoPosition -5\r")  # positional, negative, no '--'
    shell.expect(r"demo\.GotoPosition #\d+ running main")
    shell.send("\x03")
    m = shell.expect(r"stopped waiting: demo\.GotoPosition #(\d+) keeps running; abort it with: abort demo (\d+)\n")
    rq_id = int(m.group(1))
    assert d.request(rq_id).status == "running"

    shell.send("abort demo \t")  # Tab completes the id of the activity that runs
    # shown in the completion menu (" 2"), or on the line: "demo 2", or "demo2" once the escapes
    # are stripped (a redraw may skip the space with a cursor move); never a prompt's "...a2>"
    shell.expect(rf"(?:demo ?|(?<![\w>])){rq_id}\b")
    shell.send("\r")
    shell.expect(rf"demo #{rq_id} aborted")

    shell.send("demo.GotoPosition pos=1\r")
    shell.expect(r"demo\.GotoPosition: no input 'pos'; did you mean position\?")

    shell.expect(f"{NS}>")  # a Ctrl-D typed ahead, while no prompt reads, would be lost
    shell.send("\x04")
    assert shell.wait() == 0
    history = (tmp_path / "history").read_text()
    assert "+demo.GotoPosition position=0.2\n" in history and f"+abort demo {rq_id}\n" in history


def test_ampersand_sends_without_waiting(demo, shell):
    _, d = demo
    d.SetSpeed(speed=0.1)
    shell.send("demo.MoveDistance distance=-1 &\r")
    m = shell.expect(r"\n(\d+)\ndemo\.MoveDistance #(\d+) sent; abort it with: abort demo (\d+)\n")
    assert m.group(1) == m.group(2) == m.group(3)
    assert d.request(int(m.group(1))).status in ("sent", "running")
    d.Stop()
    shell.send("exit\r")
    assert shell.wait() == 0


def test_lines_become_command_lines():
    assert to_argv("demo.SetSpeed speed=0.5", VERBS) == ["call", "demo.SetSpeed", "speed=0.5"]
    assert to_argv("call demo.GotoPosition -2 &", VERBS) == ["call", "demo.GotoPosition", "-2", "--no-wait"]
    assert to_argv("demo.GotoPosition 2&", VERBS) == ["call", "demo.GotoPosition", "2", "--no-wait"]
    assert to_argv("echo demo/Mobile --field position", VERBS) == ["echo", "demo/Mobile", "--field", "position"]
    assert to_argv("   ", VERBS) == []
    with pytest.raises(UsageError, match="'&' sends a call"):
        to_argv("list &", VERBS)
    with pytest.raises(UsageError, match="cannot split"):
        to_argv("demo.X name='unclosed", VERBS)


def test_a_shell_runs_its_lines_with_the_command_parser_it_is_given(capsys):
    shell = Shell(build_parser(), unique_ns("test_shell_lines"))
    try:
        assert shell.run_line("help") == 0
        assert shell.run_line("shell") == 2
        assert shell.run_line("list &") == 2
    finally:
        shell.close()
    out, err = capsys.readouterr()
    verbs = out.splitlines()[0].removeprefix("verbs: ").split(", ")
    assert verbs == sorted(verbs) and {"abort", "bw", "call", "check", "completion", "doc", "echo", "hz", "launch",
                                       "list", "pub", "replay"} <= set(verbs)
    assert err == "already in the shell\n'&' sends a call without waiting: COMP.SERVICE [ARGS] &\n"


def test_completion_comes_from_the_live_interfaces(demo):
    client, _ = demo
    completer = LiveCompleter(InterfaceCache(client), verb_options(build_parser()))

    def complete(text: str) -> list[str]:
        return [c.text for c in completer.get_completions(Document(text), CompleteEvent(completion_requested=True))]

    assert complete("demo.Go") == ["demo.GotoPosition"]
    assert {"call", "doc", "echo", "hz", "list", "abort"} <= set(complete(""))
    assert complete("doc dem") == [f"demo.{s}" for s in
                                   ("SetSpeed", "GetSpeed", "GotoPosition", "MoveDistance", "Stop",
                                    "kill", "abort_activity", "connect_port")] + ["demo", "demo/Mobile",
                                                                                  "demo/genom_state"]
    assert complete("echo demo/M") == complete("pub demo/M") == complete("bw demo/M") == ["demo/Mobile"]
    assert complete("call demo.GotoPosition ") == ["position="]
    assert complete("demo.connect_port local=x ") == ["remote="]
    assert "--no-wait" in complete("demo.GotoPosition --n")
    assert complete("abort d") == ["demo"]


def test_history_lives_in_genomz_history_else_home(monkeypatch, tmp_path):
    monkeypatch.setenv("GENOMZ_HISTORY", str(tmp_path / "h"))
    assert history_path() == tmp_path / "h"
    monkeypatch.delenv("GENOMZ_HISTORY")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert history_path() == tmp_path / ".genomz_history"
