"""The sections of a deployment file, each read and checked into its part of the model:
``[clock]``, ``[component.NAME]`` (with ``[connect]``: :mod:`genomz.deploy.wiring`), ``[[process]]``,
``[zenoh]``, ``[mission]``, ``[report]``, ``[record]``, ``[foxglove]`` and ``[cpus]``.
Every refusal is located (:class:`~genomz.deploy.reader.Reader`). The file alone: no spec is
loaded and the runtime is not imported here (what needs the declarations is checked by
:mod:`genomz.deploy.resolve`)."""

from __future__ import annotations

import re
from genomz.deploy.reader import Reader, did_you_mean
from genomz.deploy.wiring import CONNECT
from genomz.deploy.specs import (RECORD_MODES, RESTART_POLICIES, ComponentSpec, Cores, FoxgloveSpec, MissionSpec,
                                 ProcessSpec, ProgressSpec, RecordSpec, ZenohSpec)
from genomz.record.filters import FilterError, record_filter
from genomz.excerpt import excerpt
from genomz.foxglove.access import SERVICE_ENTRY, is_loopback

__all__ = ["read_clock", "read_components", "read_processes", "read_zenoh", "read_mission", "read_report",
           "read_record", "read_foxglove", "read_cpus", "TOP"]

ACL_RIGHTS = ("read", "call", "write")
RESERVED_PROCESS_NAMES = ("launcher", "recorder", "foxglove")
"""Their files in the run folder (``launcher.tap``, ``recorder.log``, ``foxglove.log``) are the
launcher's own."""
RECORD_FILE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}\.mcap")
USER_FILE_SEPARATOR = ":"
"""Between a user name and its password in the router's user file (zenoh splits at the first)."""
TOP = ("namespace", "clock", "zenoh", "process", "component", CONNECT, "mission", "record", "report", "cpus",
       "max_payload_bytes", "foxglove")
MAX_CPU_LATENCY_US = 2_000_000_000
"""The largest CPU latency request Linux takes (its default: no constraint)."""
PINNED_HELPERS = ("launcher", "recorder", "foxglove")
"""What ``[cpus]`` may pin besides the processes: the launcher (with the clock master), the
recorder (``[record] mode = "subscriber"``) and the Foxglove server (``[foxglove] port``)."""


def read_cpus(raw: dict, r: Reader, processes: list[ProcessSpec], record: RecordSpec | None,
              foxglove: FoxgloveSpec | None = None) -> dict[int, dict[str, Cores]]:
    """``[cpus]``: ``N = { name = [core, ...], ... }`` per count of usable cores ``N``; a
    process may take ``{ tasks = [core, ...], others = [core, ...] }`` instead of a list."""
    table = r.get(raw, [], "cpus", dict, {})
    process_names = [p.name for p in processes]
    present = {"launcher": True, "recorder": bool(record and record.by_subscriber),
               "foxglove": bool(foxglove and foxglove.port)}
    names = process_names + [h for h in PINNED_HELPERS if present[h]]
    out: dict[int, dict[str, Cores]] = {}
    for key, placement in table.items():
        path = ["cpus", key]
        if not (re.fullmatch(r"[0-9]{1,6}", key) and int(key) >= 1):
            raise r.fail(path, f"expected a number of cores (1, 2, ...), got {excerpt(key)!r}")
        count = int(key)
        if not isinstance(placement, dict):
            raise r.fail(path, "expected a table: name = [core, ...]")
        out[count] = {}
        for name, value in placement.items():
            if name not in names:
                raise r.fail(path + [name], f"unknown process {excerpt(name)!r}"
                             + (did_you_mean(name, names) or f" (one of {', '.join(names)})"))
            if isinstance(value, dict) and name in process_names:
                r.known(value, path + [name], ("tasks", "others"))
                out[count][name] = Cores(_core_list(value, path + [name], "tasks", count, r),
                                         _core_list(value, path + [name], "others", count, r))
            elif isinstance(value, dict):
                raise r.fail(path + [name], "expected a list of cores: only a process splits into tasks and others")
            else:
                cores = _core_list(placement, path, name, count, r)
                out[count][name] = Cores(cores, cores)
    return out


def _core_list(table: dict, path: list[str], key: str, count: int, r: Reader) -> tuple[int, ...]:
    cores = r.get(table, path, key, list)
    if not cores or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c < count for c in cores):
        raise r.fail(path + [key], f"expected cores among 0..{count - 1} (a {count}-core machine), got {excerpt(cores)}")
    return tuple(sorted(set(cores)))


MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 100_000.0
"""The lockstep tick rates a deployment may ask for: a tick of at most 1 s of simulated time
(1e-300 Hz would be ticks of 1e300 s, every task's period rounded up to one), of at least 10 µs."""


def read_clock(raw: dict, r: Reader) -> tuple[str, float | None, float | None, int | None, int | None, float | None]:
    c = r.get(raw, [], "clock", dict, {"mode": "realtime"})
    r.known(c, ["clock"], ("mode", "rate_hz", "pace", "priority", "cpu_latency_us", "stuck_after_s"))
    mode = r.get(c, ["clock"], "mode", str, "realtime")
    if mode not in ("realtime", "lockstep"):
        raise r.fail(["clock", "mode"], f"expected realtime or lockstep, got {mode!r}")
    rate = r.get(c, ["clock"], "rate_hz", float, 200.0 if mode == "lockstep" else None)
    if mode == "lockstep" and not (rate and MIN_RATE_HZ <= rate <= MAX_RATE_HZ):
        raise r.fail(["clock", "rate_hz"], f"expected a rate in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] Hz, got {rate}")
    pace = r.positive(c, ["clock"], "pace", None)
    priority = r.get(c, ["clock"], "priority", int, None)
    if priority is not None and mode != "realtime":
        raise r.fail(["clock", "priority"], "a SCHED_FIFO priority is for mode = \"realtime\" (lockstep keeps no deadlines)")
    cpu_latency = r.get(c, ["clock"], "cpu_latency_us", int, None)
    if cpu_latency is not None and not 0 <= cpu_latency <= MAX_CPU_LATENCY_US:
        raise r.fail(["clock", "cpu_latency_us"],
                     f"expected a wake-up latency in [0, {MAX_CPU_LATENCY_US}] µs, got {cpu_latency}")
    stuck_after_s = r.positive(c, ["clock"], "stuck_after_s", None)
    return mode, rate, pace, priority, cpu_latency, stuck_after_s


COMPONENT_KEYS = ("spec", "params", "connections", "drivers", "max_payload_bytes")


def read_components(raw: dict, r: Reader, max_payload_bytes: int) -> dict[str, ComponentSpec]:
    tables = r.get(raw, [], "component", dict, {})
    out = {}
    for name, table in tables.items():
        path = ["component", name]
        r.name(name, path, "component")
        if not isinstance(table, dict):
            raise r.fail(path, f"expected a table, got {excerpt(table)}")
        r.known(table, path, COMPONENT_KEYS)
        out[name] = ComponentSpec(name, r.text(table, path, "spec"), r.get(table, path, "params", dict, {}),
                                  r.get(table, path, "connections", dict, {}), r.get(table, path, "drivers", dict, {}),
                                  None, r.count(table, path, "max_payload_bytes", max_payload_bytes))
    if not out:
        raise r.fail(["component"], "no component declared")
    for name, c in out.items():
        _check_component(r, ["component", name], c)
    return out


def _check_component(r: Reader, path: list, c: ComponentSpec) -> None:
    """What the file alone says of a component's drivers (its connections: :mod:`genomz.deploy.wiring`;
    what its declaration says of them: :mod:`genomz.deploy.resolve`)."""
    for slot, choice in c.drivers.items():
        kind = choice.get("kind") if isinstance(choice, dict) else choice
        if not isinstance(kind, str) and not (isinstance(choice, dict) and kind is None):
            raise r.fail(path + ["drivers", slot], f"expected a driver kind or {{ kind = ..., settings }}, "
                                                   f"got {excerpt(choice)}")


def read_processes(raw: dict, r: Reader, components: dict[str, ComponentSpec]) -> list[ProcessSpec]:
    tables = r.get(raw, [], "process", list, [])
    out: list[ProcessSpec] = []
    placed: dict[str, str] = {}
    for i, t in enumerate(tables):
        path = ["process", i]
        if not isinstance(t, dict):
            raise r.fail(path, f"expected a table, got {excerpt(t)}")
        r.known(t, path, ("name", "components", "restart", "max_restarts", "after", "host"))
        name = r.name(r.get(t, path, "name", str), path + ["name"], "process")
        if name in RESERVED_PROCESS_NAMES:
            raise r.fail(path + ["name"], f"{name!r} is the launcher's own (its files in the run folder)")
        if any(p.name == name for p in out):
            raise r.fail(path + ["name"], f"duplicate process name {name!r}")
        comps = r.texts(t, path, "components")
        for c in comps:
            if c not in components:
                raise r.fail(path + ["components"], f"unknown component {excerpt(c)!r}" + did_you_mean(c, list(components)))
            if c in placed:
                raise r.fail(path + ["components"], f"component {c!r} is already in process {placed[c]!r}")
            placed[c] = name
        restart = r.get(t, path, "restart", str, "never")
        if restart not in RESTART_POLICIES:
            raise r.fail(path + ["restart"], f"expected one of {', '.join(RESTART_POLICIES)}, got {restart!r}")
        max_restarts = r.get(t, path, "max_restarts", int, 3)
        if max_restarts < 0:
            raise r.fail(path + ["max_restarts"], "expected 0 or more")
        host = r.get(t, path, "host", str, "127.0.0.1")
        if not (re.fullmatch(r"127\.\d{1,3}\.\d{1,3}\.\d{1,3}", host) and max(map(int, host.split("."))) <= 255):
            raise r.fail(path + ["host"], f"expected a loopback address 127.x.y.z, got {host!r}")
        out.append(ProcessSpec(name, comps, restart, max_restarts, r.texts(t, path, "after", []), host))
    unplaced = [c for c in components if c not in placed]
    if unplaced and tables:
        raise r.fail(["component", unplaced[0]], "not in any process")
    if unplaced:
        out.append(ProcessSpec("main", unplaced))  # no [[process]]: one process hosts all
    names = [p.name for p in out]
    for i, p in enumerate(out):
        for a in p.after:
            if a not in names:
                raise r.fail(["process", i, "after"], f"unknown process {excerpt(a)!r}")
    _check_acyclic(r, out)
    for i, p in enumerate(out):
        if not p.components:
            raise r.fail(["process", i, "components"], f"process {p.name!r} hosts no component (name at least one)")
    return out


def _check_acyclic(r: Reader, processes: list[ProcessSpec]) -> None:
    """Depth first along ``after``, with a stack of its own (a chain of thousands of processes
    must not exhaust Python's); a process met again on the current trail closes a cycle."""
    after = {p.name: p.after for p in processes}
    done: set[str] = set()
    for p in processes:
        trail: list[str] = []
        on_trail: set[str] = set()
        stack: list[tuple[str, int]] = [(p.name, 0)]
        while stack:
            n, next_i = stack.pop()
            if next_i == 0:
                if n in on_trail:
                    _refuse_cycle(r, processes, trail[trail.index(n):] + [n])
                if n in done:
                    continue
                trail.append(n)
                on_trail.add(n)
            if next_i < len(after[n]):
                stack.append((n, next_i + 1))
                stack.append((after[n][next_i], 0))
            else:
                trail.pop()
                on_trail.discard(n)
                done.add(n)


def _refuse_cycle(r: Reader, processes: list[ProcessSpec], cycle: list[str]) -> None:
    idx = next(i for i, p in enumerate(processes) if p.name == cycle[0])
    shown = cycle if len(cycle) <= 8 else cycle[:4] + ["…"] + cycle[-3:]
    raise r.fail(["process", idx, "after"], f"cycle in after: {' -> '.join(shown)}")


def read_zenoh(raw: dict, r: Reader) -> ZenohSpec:
    z = r.get(raw, [], "zenoh", dict, {})
    path = ["zenoh"]
    r.known(z, path, ("router", "listen", "connect", "users", "acl", "component_user", "tls"))
    spec = ZenohSpec(router=r.get(z, path, "router", bool, False),
                     listen=r.texts(z, path, "listen", ["tcp/127.0.0.1:0"]),
                     connect=r.texts(z, path, "connect", []),
                     users=_users(z, r),
                     acl=r.get(z, path, "acl", dict, {}),
                     component_user=r.text(z, path, "component_user", None),
                     tls=r.get(z, path, "tls", dict, {}))
    for key in ("listen", "connect"):
        for i, e in enumerate(getattr(spec, key)):
            if not _ENDPOINT.fullmatch(e):
                raise r.fail(path + [key, i], f"expected endpoints like tcp/127.0.0.1:7447, got {excerpt(e)!r}")
    if (spec.users or spec.acl) and not spec.router:
        raise r.fail(path + ["users"], "authentication and access control need router = true")
    if spec.users and spec.component_user not in spec.users:
        raise r.fail(path + ["component_user"], "expected the user (one of users) the components connect as")
    for user in spec.acl:
        rights = r.texts(spec.acl, path + ["acl"], user)
        if user not in spec.users:
            raise r.fail(path + ["acl", user], "not one of users")
        bad = [x for x in rights if x not in ACL_RIGHTS]
        if bad:
            raise r.fail(path + ["acl", user], f"unknown right {excerpt(bad[0])!r} (rights: {', '.join(ACL_RIGHTS)})")
    r.known(spec.tls, path + ["tls"], TLS_FILES)
    for key in spec.tls:
        r.text(spec.tls, path + ["tls"], key)
    return spec


_ENDPOINT = re.compile(r"[a-z][a-z0-9\-]*/[^\s]+")
TLS_FILES = ("root_ca_certificate", "listen_certificate", "listen_private_key")


def _users(z: dict, r: Reader) -> dict[str, str]:
    """``[zenoh.users]``: user -> password, both written in the router's user file (a line each,
    ``user:password``): no control character in either (a newline would add a user), no ``:``
    in a user name, no empty user name."""
    path = ["zenoh", "users"]
    users = r.get(z, ["zenoh"], "users", dict, {})
    for user in users:
        r.printable(user, path + [user])
        if not user or USER_FILE_SEPARATOR in user:
            raise r.fail(path + [user], f"user name {excerpt(user)!r} refused: expected a non-empty name "
                                        f"without {USER_FILE_SEPARATOR!r}")
        r.text(users, path, user)
    return users


def read_mission(raw: dict, r: Reader, components: dict[str, ComponentSpec]) -> MissionSpec | None:
    m = r.get(raw, [], "mission", dict, None)
    if m is None:
        return None
    path = ["mission"]
    r.known(m, path, ("call", "args", "timeout_s", "progress"))
    call = r.get(m, path, "call", str)
    comp = call.partition(".")[0]
    if comp not in components:
        raise r.fail(path + ["call"], f"unknown component {excerpt(comp)!r}")
    args = r.get(m, path, "args", dict, {})
    timeout = r.positive(m, path, "timeout_s", None)
    return MissionSpec(call, args, timeout, _progress(m, r, components))


def _progress(m: dict, r: Reader, components: dict[str, ComponentSpec]) -> ProgressSpec | None:
    p = r.get(m, ["mission"], "progress", dict, None)
    if p is None:
        return None
    path = ["mission", "progress"]
    r.known(p, path, ("port", "fields"))
    name = r.get(p, path, "port", str)
    comp = name.partition("/")[0]
    if comp not in components:
        raise r.fail(path + ["port"], f"unknown component {excerpt(comp)!r} (expected COMPONENT/PORT)"
                     + did_you_mean(comp, list(components)))
    fields = r.texts(p, path, "fields")
    if not fields:
        raise r.fail(path + ["fields"], "name at least one field to show")
    return ProgressSpec(name, list(fields))


def read_report(raw: dict, r: Reader) -> str | None:
    rep = r.get(raw, [], "report", dict, None)
    if rep is None:
        return None
    r.known(rep, ["report"], ("module",))
    return _module_name(rep, ["report"], "module", r)


def read_foxglove(raw: dict, r: Reader) -> FoxgloveSpec | None:
    """``[foxglove]``: the application module that says what the robot looks like (``view``,
    used by the live server and by ``genomz export``), and the port (and host) the launcher
    serves the namespace on while the deployment runs; no ``port``: the launcher serves
    nothing. The rest says who may do what there (docs/deployment.md, "[foxglove]")."""
    fox = r.get(raw, [], "foxglove", dict, None)
    if fox is None:
        return None
    path = ["foxglove"]
    r.known(fox, path, ("port", "host", "view", "allow_remote", "origins", "services", "anonymous", "user"))
    port = r.get(fox, path, "port", int, None)
    if port is not None and not 0 < port < 65536:
        raise r.fail(path + ["port"], f"expected a TCP port in 1..65535, got {port}")
    host = r.get(fox, path, "host", str, "127.0.0.1")
    if not re.fullmatch(r"[A-Za-z0-9.:\-]+", host):
        raise r.fail(path + ["host"], f"expected a host name or address, got {excerpt(host)!r}")
    allow_remote = r.get(fox, path, "allow_remote", bool, False)
    if not allow_remote and not is_loopback(host):
        raise r.fail(path + ["host"], f"{host} is not a loopback address: other hosts could connect; "
                                      "add allow_remote = true if that is meant")
    view = _module_name(fox, path, "view", r) if "view" in fox else None
    allow, deny = _foxglove_services(fox, r)
    return FoxgloveSpec(port, host, view, allow_remote, _origins(fox, r), allow, deny,
                        _anonymous(fox, r), _foxglove_user(raw, fox, r))


def _origins(fox: dict, r: Reader) -> tuple[str, ...]:
    origins = r.texts(fox, ["foxglove"], "origins", [])
    for i, origin in enumerate(origins):
        if not re.fullmatch(r"[a-z][a-z0-9+.\-]*://[^\s/]*", origin.rstrip("/")):
            raise r.fail(["foxglove", "origins", i], f"expected an origin (scheme://host[:port]), got {excerpt(origin)!r}")
    return tuple(o.rstrip("/") for o in origins)


def _foxglove_services(fox: dict, r: Reader) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``services = {allow = [...], deny = [...]}``: entries ``SERVICE`` or ``COMPONENT/SERVICE``."""
    path = ["foxglove", "services"]
    services = r.get(fox, ["foxglove"], "services", dict, {})
    r.known(services, path, ("allow", "deny"))
    lists = {}
    for key in ("allow", "deny"):
        lists[key] = r.texts(services, path, key, [])
        for i, entry in enumerate(lists[key]):
            if not SERVICE_ENTRY.fullmatch(entry):
                raise r.fail(path + [key, i], f"expected SERVICE or COMPONENT/SERVICE, got {excerpt(entry)!r}")
    both = sorted(set(lists["allow"]) & set(lists["deny"]))
    if both:
        raise r.fail(path + ["deny"], f"{both[0]!r} is both allowed and denied")
    return tuple(lists["allow"]), tuple(lists["deny"])


def _anonymous(fox: dict, r: Reader) -> tuple[str, ...]:
    rights = r.texts(fox, ["foxglove"], "anonymous", [])
    if any(right != "read" for right in rights):
        raise r.fail(["foxglove", "anonymous"], "expected [] or [\"read\"]: a client without a token never calls")
    return tuple(rights)


def _foxglove_user(raw: dict, fox: dict, r: Reader) -> str | None:
    user = r.text(fox, ["foxglove"], "user", None)
    acl = raw.get("zenoh", {}).get("acl", {}) if isinstance(raw.get("zenoh"), dict) else {}
    if user is not None and user not in acl:
        raise r.fail(["foxglove", "user"], f"expected a user of [zenoh.acl], got {excerpt(user)!r}")
    return user


def _module_name(table: dict, path: list[str], key: str, r: Reader) -> str:
    """A module name (that it can be found is checked when resolved: it imports its packages)."""
    module = r.get(table, path, key, str)
    if not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", module):
        raise r.fail(path + [key], f"expected a module name (a.b.c), got {excerpt(module)!r}")
    return module


def read_record(raw: dict, r: Reader, ns: str) -> RecordSpec | None:
    """``[record]``; its topics read as the launcher reads them, in namespace ``ns``."""
    rec = r.get(raw, [], "record", dict, None)
    if rec is None:
        return None
    path = ["record"]
    r.known(rec, path, ("enabled", "path", "topics", "mode"))
    mode = r.get(rec, path, "mode", str, "taps")
    if mode not in RECORD_MODES:
        raise r.fail(path + ["mode"], f"expected {' or '.join(RECORD_MODES)}, got {excerpt(mode)!r}")
    file = r.get(rec, path, "path", str, "session.mcap")
    if not RECORD_FILE.fullmatch(file) or ".." in file:
        raise r.fail(path + ["path"], f"expected a file name ending in .mcap, written in the run folder "
                                      f"(no folder, no ..), got {excerpt(file)!r}")
    topics = r.texts(rec, path, "topics", [])
    for i, topic in enumerate(topics):
        try:
            record_filter(topic, ns)
        except FilterError as e:
            raise r.fail(path + ["topics", i], str(e)) from None
    return RecordSpec(r.get(rec, path, "enabled", bool, True), file, topics, mode)
