"""Lockstep: a whole deployment stepped tick by tick, deterministic across processes.

The master publishes tick ``k`` on ``<ns>/@clock`` as a sample ``[t_s, k, {"tick": k, "t_s":
t_s, "seqs": {"comp/port": seq}}]``, where ``seqs`` are the out-port sequence numbers every
participant reached at the end of tick ``k - 1``. Each participant:

1. waits until each of its in ports has received what its writer reached (``seqs``), or its
   writer is gone (what it still had in flight will not come), and pins the port there:
   during tick ``k`` a reader sees the value as of the end of tick ``k - 1``,
   never a newer one, whatever the processes' speeds;
2. runs the periodic tasks due at ``t_s``, one at a time in declaration order (so that tasks
   sharing ids fields interleave the same way every run);
3. reports ``{"tick": k, "seqs": {port: seq}, "next_s": t}`` on ``<ns>/@clock/done/<comp>``,
   ``next_s`` being when its first task is due next.

The master publishes tick ``k + 1`` once every participant due at tick ``k`` reported it. Runs with the
same inputs then give the same port data, bit for bit, as fast as the CPUs allow. Within a
tick, time does not advance: codels see ``now_s() == t_s``.

Before tick 0 the master takes a census: it publishes tick -1, which every participant answers
(as a resend of the report of the tick it is at) with the sequence numbers its out ports reached
before ticking began. Tick 0 then pins every port fed by a participant at that census, like any
other tick, so that a reader at tick 0 sees the same samples in every run, however quick a
writer's tick-0 sample is.

The master re-sends the current tick when a participant stays silent for a while (a subscriber
declared late may have missed it); participants ignore ticks they have already run. A
participant whose liveliness token goes away once ticking started (its process died) is dropped:
the others tick on without it, and its in-port readers see its ports go stale. When its token
comes back (the launcher restarted it), it is a participant again from the tick under way: it
takes that tick as its first, its in ports pin on the current seqs, and its out ports' seqs,
begun again, are a new epoch for their readers (below). A tick that makes no progress for
``stuck_after_s`` of wall time ends the run, and so does waiting that long for a participant's
liveliness before the census: the master stops and says which tick waited for whom
(:attr:`ClockMaster.stuck`).

A writer's seqs going back is a new epoch of it (:class:`~genomz.runtime.ports.InPort`): when the
master's target for a port goes back (its writer restarted), the reader waits for the new
epoch's samples, asking the writer for its last one; when a sample went back on its own (forged,
or a restart not yet reported), the highest seq the earlier epochs reached still counts as
received until a tick finds the current epoch at its target. A target of 0 or less (the writer
wrote nothing) waits for nothing, whatever was forged. None of it ever makes a tick wait for a
sample that will not come. Ticks and reports are checked as samples are (their seqs 64-bit
integers, a tick's time finite).

Only the run's processes can tick it: with the run's key (:mod:`genomz.runtime.lockstep.auth`, the
launcher's for each run), reports and ticks through Zenoh carry a tag of it as their attachment,
hellos and reports on the link are sealed with one, and a participant takes link datagrams only
from the master's socket; the master drops and counts (:attr:`ClockMaster.refused`) the reports
that fail, so a forged report never moves the clock nor sets a target. A participant takes an
authentic tick even when it skips ahead (the master's: nothing of it was due, or it was dropped
and is back); without the key, one that skips past its ``next_s`` is not the master's.

Between the launcher and the processes of its host, ticks and reports travel over the clock link
(:mod:`genomz.runtime.lockstep.link`, Unix datagrams) instead: the same messages, one thread hop
instead of four; the master still publishes each tick on ``<ns>/@clock`` for everyone else.
On the link, reports also carry the samples written during the tick, and the master relays them
with the next tick each participant takes: step 1 then finds them there and waits for nothing.
On the link too, a participant gets only the ticks it is due at (``next_s``), and one at least
every :data:`MAX_SKIP_S` of simulated time: a process whose tasks all wait for a later tick is
not woken for nothing (the force sensor and the supervisor run every 10 ms on a 5 ms tick).
Through Zenoh every participant still receives every tick; the master waits only for those due.

The package's modules: :mod:`~genomz.runtime.lockstep.master` (the master, in the launcher),
:mod:`~genomz.runtime.lockstep.participant` (the clock a participant's exec tasks run on),
:mod:`~genomz.runtime.lockstep.wire` (ticks and reports as both sides encode and check them),
:mod:`~genomz.runtime.lockstep.link` (the clock link) and :mod:`~genomz.runtime.lockstep.auth`
(the run's key). Master and participant import neither each other.
"""

from genomz.runtime.lockstep.auth import CLOCK_KEY_ENV, key_from_env, new_key
from genomz.runtime.lockstep.link import MasterLink, ParticipantLink, new_link_address, relayed
from genomz.runtime.lockstep.master import MAX_SKIP_S, STUCK_AFTER_S, ClockMaster, TickObserver
from genomz.runtime.lockstep.participant import LockstepClock, PinnedPorts
from genomz.runtime.lockstep.wire import CENSUS_TICK, done_key

__all__ = ["CENSUS_TICK", "CLOCK_KEY_ENV", "MAX_SKIP_S", "STUCK_AFTER_S", "ClockMaster", "LockstepClock", "MasterLink",
           "ParticipantLink", "PinnedPorts", "TickObserver", "done_key", "key_from_env", "new_key",
           "new_link_address", "relayed"]
