"""The Foxglove server a deployment asks for (``[foxglove] port``): ``genomz foxglove`` in a
process of its own, serving the namespace while the deployment runs, stopped last.

Under an ACL the launcher makes, for the run, a token per user of the ACL (``RUN/foxglove-tokens``,
its owner's only; the URL it prints carries ``[foxglove] user``'s), and a zenoh account of the
server's own with ``read`` (and ``call`` if a user of the ACL may call): not the components'."""

from __future__ import annotations

import contextlib
import errno
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

from genomz.deploy.network import Account, write_owner_only
from genomz.deploy.spawn import LaunchError, log_tail
from genomz.deploy.specs import Deployment, FoxgloveSpec
from genomz.foxglove.access import Rights, ServicePolicy, new_token
from genomz.procs import stop_processes

__all__ = ["FoxgloveServer", "SERVING", "TOKENS_FILE", "RIGHTS_FILE", "ZENOH_USER"]

SERVING = re.compile(r"^foxglove: serving (wss?://\S+)$", re.MULTILINE)
"""The line ``genomz foxglove`` prints once it listens."""
STOP_S = 10.0
"""Time the server has to stop after SIGINT, before SIGKILL."""
TOKENS_FILE = "foxglove-tokens"
RIGHTS_FILE = "foxglove-rights.json"
ZENOH_USER = "genomz-foxglove"
"""The server's zenoh account under an ACL (suffixed if the deployment has a user of that name)."""


class FoxgloveServer:
    """``genomz --ns NS foxglove --host H --port P --deployment RUN/deployment.toml --log-dir RUN
    [--view MODULE]``, its output in ``RUN/foxglove.log``."""

    def __init__(self, d: Deployment, run_dir: Path):
        assert d.foxglove is not None and d.foxglove.port is not None
        self.spec: FoxgloveSpec = d.foxglove
        self.d = d
        self.ns = d.namespace
        self.run_dir = run_dir
        self.log_file = run_dir / "foxglove.log"
        self.proc: subprocess.Popen | None = None
        self.address: str | None = None
        """``ws://127.0.0.1:8765``, once it serves."""
        acl = d.zenoh.acl if d.zenoh.router else {}
        self.tokens = {user: new_token() for user in acl}
        self.account = Account(_free_name(ZENOH_USER, d.zenoh.users), new_token(),
                               ("read", "call") if any("call" in r for r in acl.values()) else ("read",)) \
            if acl else None
        """The server's own zenoh account, for the router to know."""

    @classmethod
    def of(cls, d: Deployment, run_dir: Path) -> "FoxgloveServer | None":
        """The server ``d`` asks for, if any."""
        return cls(d, run_dir) if d.foxglove and d.foxglove.port else None

    def command(self) -> list[str]:
        """The view and the rights are given as well: the run folder's copy of the file has not
        the ``--set`` overrides."""
        view = ["--view", self.spec.view] if self.spec.view else []
        tokens = ["--tokens", str(self.run_dir / TOKENS_FILE)] if self.tokens else []
        tls = self.d.zenoh.tls if self.d.zenoh.router else {}
        secure = ["--tls-cert", str(self.d.base / tls["listen_certificate"]),
                  "--tls-key", str(self.d.base / tls["listen_private_key"])] \
            if "listen_certificate" in tls and "listen_private_key" in tls else []
        return [sys.executable, "-m", "genomz.cli", "--ns", self.ns, "foxglove", "--host", self.spec.host,
                "--port", str(self.spec.port), "--deployment", str(self.run_dir / "deployment.toml"),
                "--log-dir", str(self.run_dir), *view, *tokens, *secure, *self._rights_options()]

    def _rights_options(self) -> list[str]:
        """What the launcher decided, in ``RUN/foxglove-rights.json``: the run folder's copy of
        the file has not the ``--set`` overrides."""
        return ["--rights", str(self.run_dir / RIGHTS_FILE)] + (["--allow-remote"] if self.spec.allow_remote else [])

    def rights(self) -> Rights:
        spec, acl = self.spec, self.d.zenoh.acl if self.d.zenoh.router else {}
        return Rights({u: frozenset(r) for u, r in acl.items()} if acl else None, frozenset(spec.anonymous),
                      spec.origins, ServicePolicy(spec.allow_services, spec.deny_services))

    def accounts(self) -> tuple[Account, ...]:
        return (self.account,) if self.account else ()

    def url(self) -> str | None:
        """Where to open it: the address, with ``[foxglove] user``'s token under an ACL."""
        if self.address is None or self.spec.user not in self.tokens:
            return self.address
        return f"{self.address}/?token={self.tokens[self.spec.user]}"

    def refuse_a_port_in_use(self) -> None:
        """Before anything starts: a port another program listens on is said at once (one
        a closed connection still holds, in TIME_WAIT, is free to listen on)."""
        with socket.socket(socket.AF_INET6 if ":" in self.spec.host else socket.AF_INET) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((self.spec.host, self.spec.port))
            except OSError as e:
                why = "the port is in use" if e.errno == errno.EADDRINUSE else (e.strerror or str(e)).lower()
                raise LaunchError(f"cannot serve Foxglove on {self._where()}: {why} "
                                  f"(choose another with --set foxglove.port=N)") from None

    def start(self, env: dict[str, str], preexec: Callable[[], None], timeout_s: float) -> str:
        """Start it and wait, at most ``timeout_s``, for it to serve: where to open it (:meth:`url`)."""
        write_owner_only(self.run_dir / RIGHTS_FILE, self.rights().document())
        if self.tokens:
            write_owner_only(self.run_dir / TOKENS_FILE, "".join(f"{u} {t}\n" for u, t in self.tokens.items()))
        if self.account:
            env = {**env, "GENOMZ_ZENOH_USER": self.account.user, "GENOMZ_ZENOH_PASSWORD": self.account.password}
        with open(self.log_file, "w", buffering=1) as log:
            self.proc = subprocess.Popen(self.command(), stdout=log, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, env=env, preexec_fn=preexec)
        deadline = time.monotonic() + timeout_s
        while True:
            found = SERVING.search(self._log())
            if found:
                self.address = found.group(1)
                return self.url() or self.address
            if self.proc.poll() is not None:
                raise LaunchError(f"the Foxglove server on {self._where()} exited with {self.proc.returncode} "
                                  f"before serving\n{self._tail()}")
            if time.monotonic() > deadline:
                raise LaunchError(f"the Foxglove server on {self._where()} did not serve within "
                                  f"{timeout_s:.0f} s\n{self._tail()}")
            time.sleep(0.05)

    def outcome(self) -> dict:
        """Where it served, its pid and its exit status (None: still running, or never started)."""
        return {"address": self.address, "pid": self.proc.pid if self.proc else None,
                "exit": self.proc.returncode if self.proc else None}

    def stop(self) -> None:
        if self.proc is not None:
            stop_processes([self.proc], [(signal.SIGINT, STOP_S), (signal.SIGKILL, 0.0)])

    def _where(self) -> str:
        host = f"[{self.spec.host}]" if ":" in self.spec.host else self.spec.host
        return f"{host}:{self.spec.port}"

    def _log(self) -> str:
        with contextlib.suppress(OSError):
            return self.log_file.read_text(errors="replace")
        return ""

    def _tail(self) -> str:
        return log_tail(self.log_file)


def _free_name(name: str, taken: dict[str, str]) -> str:
    n = 1
    while (candidate := name if n == 1 else f"{name}-{n}") in taken:
        n += 1
    return candidate
