"""The lock-step protocol's rules: clock modes, admission of messages, named timeouts.

Pure functions and constants (no transport, no I/O), shared by the agent node and the
coordinator (``runtime/lockstep/``): ``check_sync`` checks the clock mode, ``waits_for`` is
the crash rule and ``progress_due`` the progress ticks. Each ``admit_*`` function returns
None for a message the receiver takes, or the rejection kind the message is counted under.
The rules in prose: docs/runtime.md and docs/wire-format.md, "Reliability and security".
"""

from __future__ import annotations

from zenform.runtime.wire import codec

#: what starts a tick: the coordinator's Grant every tick, or (after tick 0) the neighbours'
#: messages of the tick before
COORDINATOR, NEIGHBOURS = "coordinator", "neighbours"
SYNCS = (COORDINATOR, NEIGHBOURS)
#: the clock of ``zenform run`` and the multi-host commands when ``--sync`` is not given
DEFAULT_SYNC = NEIGHBOURS

#: neighbour sync: an acknowledgement to the coordinator every this many ticks (progress)
PROGRESS_EVERY = 64
#: neighbour sync: an agent looks for a Stop on the grant key every this many ticks
STOP_POLL_EVERY = 16
#: the coordinator reads crashing agents' records that wait on the result keys this often
RESULT_DRAIN_EVERY = 16
#: the coordinator looks at the clock for a progress report only every this many ticks
PROGRESS_CHECK_EVERY = 64

# --- timeouts (s): one definition each ---------------------------------------------------
#: the bounded wait for any message owed within a tick (``--wait-timeout``)
WAIT_TIMEOUT = 10.0
#: start-up: an agent's wait for its listeners and the first grant, the coordinator's wait
#: for every agent (a process already started elsewhere)
STARTUP_TIMEOUT = 60.0
#: start-up on this machine (``run_distributed``): includes spawning N interpreters
LOCAL_STARTUP_TIMEOUT = 120.0
#: start-up of a multi-host run (``zenform coordinator`` / ``agent``): agents started by hand
MULTIHOST_STARTUP_TIMEOUT = 600.0
#: start-up: an agent repeats its ``Hello`` this often until the first grant
HELLO_EVERY = 0.25
#: the shortest wait for what comes after the ticks (results, Stop): they carry histories
END_WAIT_FLOOR = 30.0
#: after an abort, how long the coordinator collects the surviving agents' records
PARTIAL_WAIT = 2.0
#: after an abort, how long an agent keeps its session open for its record to leave
ABORT_LINGER = 3.0
#: after the Stop, how long the coordinator keeps its token for the agents to read it
STOP_LINGER = 5.0
#: an agent's token gone: how long to watch whether this process lost the router as well
#: (a killed router drops every token a moment before the session notices the lost link)
ROUTER_LOSS_GRACE = 0.3


def end_timeout(wait_timeout: float) -> float:
    """The bounded wait for the end of a run (results, Stop, a crashing agent's record)."""
    return max(wait_timeout, END_WAIT_FLOOR)


def every(k: int, period: int) -> bool:
    """Whether tick k is one of every ``period``-th ticks (0, period, 2 period, ...)."""
    return k % period == 0


def progress_due(k: int, n_ticks: int) -> bool:
    """Neighbour sync: whether an agent acknowledges tick k to the coordinator."""
    return (k + 1) % PROGRESS_EVERY == 0 or k == n_ticks - 1


def check_sync(scenario, sync: str) -> str:
    """``sync`` if it names a clock (ValueError otherwise). Both clocks run every scenario:
    faults, crashes and the Section 6 extensions included (see the module docstring)."""
    if sync not in SYNCS:
        raise ValueError(f"sync {sync!r} is neither {COORDINATOR!r} nor {NEIGHBOURS!r}")
    return sync


def waits_for(crash: dict[int, int], j: int, k: int) -> bool:
    """Neighbour sync: whether a receiver starting tick k waits for neighbour j's message of
    tick k-1 (j computes ticks below its crash tick ``crash[j]`` only)."""
    return k - 1 < crash.get(j, k)


# --- admission at an agent ---------------------------------------------------------------

def admit_state(st, j: int, *, last_seq: int, pending: int, k: int, n_ticks: int,
                length: int) -> str | None:
    """A message on ``agent/<j>/state`` taken as j's next broadcast: j's, the seq after the
    last one held (``last_seq``) and the ``pending`` ones kept, of a tick not yet past,
    with the vector length of j's initial broadcast."""
    if type(st) is not codec.State:
        return "unexpected"
    if st.sender != j:
        return "sender"
    if st.seq <= last_seq + pending:
        return "replay"             # a copy of a broadcast already held, kept or used
    if st.seq != last_seq + pending + 1 or st.tick >= n_ticks or st.tick < k - 1:
        return "tick"
    if len(st.values) != length:
        return "malformed"
    return None


def admit_quiet(msg, j: int, *, k: int, after: int, last_seq: int, n_ticks: int) -> str | None:
    """Neighbour sync: j's quiet note on ``agent/<j>/tick`` read during tick k (an Ack with
    ``broadcast`` false: j did not broadcast at the end of ``msg.tick``): of a tick not yet
    past and after j's last note ``after``, with a seq not below the last one held."""
    if type(msg) is not codec.Ack:
        return "unexpected"
    if msg.sender != j:
        return "sender"
    if msg.tick <= after or msg.tick < k - 1:
        return "replay"
    if msg.broadcast or msg.tick >= n_ticks or msg.seq < last_seq:
        return "tick"
    return None


def admit_grant(msg, k: int) -> str | None:
    """The grant of the tick after k (the agent's last)."""
    if type(msg) is not codec.Grant:
        return "unexpected"
    if msg.tick != k + 1:
        return "replay" if msg.tick <= k else "tick"
    return None


# --- admission at the coordinator --------------------------------------------------------

def admit_ack(msg, k: int, n: int, seen) -> str | None:
    """Coordinator clock: agent ``msg.sender``'s first acknowledgement of tick k."""
    if msg.sender >= n:
        return "sender"
    if msg.tick != k:
        return "replay" if msg.tick < k else "tick"
    if seen[msg.sender]:
        return "replay"
    return None


def admit_progress(msg, last: int, n_ticks: int, crash_tick: int | None = None) -> str | None:
    """Neighbour sync: a progress acknowledgement after the agent's ``last`` one, or its
    crash notice (tick ``crash_tick``, the scheduled crash tick it never computes)."""
    k = msg.tick
    if k <= last:
        return "replay"
    if k == crash_tick and not msg.broadcast:
        return None
    if k >= n_ticks or not progress_due(k, n_ticks) or (crash_tick is not None and k > crash_tick):
        return "tick"
    return None


def admit_hello(msg, n: int, admitted) -> str | None:
    """An agent's ``Hello`` admitting it to the run (a repeat of an admitted one: None too,
    so the repeats the agent sends until the first grant are not counted as foreign)."""
    if type(msg) is not codec.Hello:
        return "unexpected"
    if msg.sender >= n:
        return "sender"
    return None


def admit_result(msg, n: int, results) -> str | None:
    """An agent's one ``Result``."""
    if type(msg) is not codec.Result:
        return "unexpected"
    if msg.sender >= n:
        return "sender"
    if msg.sender in results:
        return "replay"
    return None
