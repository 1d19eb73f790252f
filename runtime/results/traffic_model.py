"""Message counts implied by a run's trigger instants and its graph (no transport needed).

``periodic_baseline`` gives the broadcasts and deliveries of the event-triggered run beside
those of broadcasting every tick, and the two planes. ``clock_plane`` counts the messages
that the lock-step clock of ``sync`` would send for these trigger instants. So ``zenform
sim`` writes the same counts as a distributed run, with no kernel bytes, since nothing ran.
docs/wire-format.md, "Traffic accounting".
"""

from __future__ import annotations

from zenform.agents import graphs
from zenform.agents.scenario import Scenario
from zenform.runtime.network.faults import crash_ticks
from zenform.runtime.wire import protocol


def computed_ticks(scenario: Scenario) -> list[int]:
    """How many ticks each follower computes (all of them, or up to its scheduled crash)."""
    n_ticks, n = int(scenario.n_ticks), int(scenario.n_followers)
    crash = {}
    if not scenario.plain:
        crash = crash_ticks(scenario)
    return [min(n_ticks, int(crash.get(i, n_ticks))) for i in range(n)]


def _deliveries(scenario: Scenario, trigger_ticks) -> int:
    """Broadcasts handed to a receiver: j's broadcast of tick k to each listener i that takes
    it at tick k + 1 (every listener does, but one crashed before tick k + 1)."""
    n_ticks, ticks = int(scenario.n_ticks), computed_ticks(scenario)
    total = 0
    for j, ks in enumerate(trigger_ticks):
        for i in graphs.listeners(scenario.adjacency, j):
            last = ticks[i] if ticks[i] == n_ticks else ticks[i] - 1    # the last tick i takes states at
            total += sum(1 for k in ks if k + 1 <= last)
    return total


def clock_plane(scenario: Scenario, sync: str = protocol.COORDINATOR, trigger_ticks=None) -> dict:
    """The clock plane's messages under ``sync`` (``planes.clock`` of ``traffic.json``) for
    these trigger instants (None: as if no agent broadcast, the most quiet notes)."""
    n_ticks = int(scenario.n_ticks)
    ticks = computed_ticks(scenario)
    if protocol.check_sync(scenario, sync) == protocol.COORDINATOR:
        grants, acks, notes = n_ticks + 1, sum(ticks), 0
    else:
        sent = [0] * len(ticks) if trigger_ticks is None else \
            [sum(1 for k in ks if k < t) for ks, t in zip(trigger_ticks, ticks)]
        grants, notes = 1, sum(ticks) - sum(sent)
        acks = sum(sum(1 for k in range(t) if protocol.progress_due(k, n_ticks)) for t in ticks)
    return {"sync": sync, "messages": grants + acks + notes, "grants": grants, "acks": acks,
            "tick_notes": notes, "payload_bytes": None, "kernel_bytes": None}


def default_sync() -> str:
    """The clock ``zenform run`` uses when ``--sync`` is not given."""
    return protocol.DEFAULT_SYNC


def periodic_baseline(scenario: Scenario, trigger_ticks, sync: str | None = None) -> dict:
    """Event-triggered against periodic message counts (broadcasts and deliveries), and the
    two planes (the clock plane's under ``sync``, default ``default_sync()``; the clock
    plane's messages under each clock in ``planes.clock.by_sync``)."""
    sync = default_sync() if sync is None else sync
    n_ticks = scenario.n_ticks
    duration = getattr(scenario.time, "duration", n_ticks * float(scenario.time.tick))
    sent = [int(len(k)) for k in trigger_ticks]
    fan = [len(graphs.listeners(scenario.adjacency, j)) for j in range(scenario.n_followers)]
    delivered = _deliveries(scenario, trigger_ticks)
    periodic = n_ticks * scenario.n_followers
    periodic_delivered = n_ticks * sum(fan)
    ratio = sum(sent) / periodic if periodic else None
    clock = clock_plane(scenario, sync, trigger_ticks)
    clock["of_periodic"] = clock["messages"] / periodic if periodic else None
    clock["by_sync"] = {s: clock_plane(scenario, s, trigger_ticks)["messages"] for s in protocol.SYNCS}
    return {
        "traffic_version": 3,
        "planes": {"control": {"messages": sum(sent), "deliveries": delivered, "of_periodic": ratio,
                               "payload_bytes": None, "kernel_bytes": None},
                   "clock": clock},
        "state_messages_sent": sum(sent),
        "state_messages_offered": delivered,
        "periodic_baseline_messages": periodic,
        "periodic_baseline_delivered": periodic_delivered,
        "event_to_periodic_ratio": ratio,
        "state_messages_per_second": sum(sent) / duration,
        "per_agent_sent": sent,
    }


def _share(v) -> str:
    return "" if v is None else f" ({v:.1%} of periodic)"


def plane_summary(traffic: dict) -> str:
    """The two planes in one phrase, the clock's cost beside the control plane's share:
    ``control plane: 3,154 state messages (78.8% of periodic); clock plane: 4,065 messages (...)``
    (an old ``traffic.json`` without ``planes``: the States and the sync messages)."""
    planes = traffic.get("planes")
    if not isinstance(planes, dict):
        sent, ratio = traffic.get("state_messages_sent", 0), traffic.get("event_to_periodic_ratio")
        sync = traffic.get("sync_messages")
        tail = "" if sync is None else f"; clock plane: {sync:,} messages"
        return f"control plane: {sent:,} state messages{_share(ratio)}{tail}"
    control, clock = planes["control"], planes["clock"]
    label = f", {clock['sync']} clock" if clock.get("sync") else ""
    share = clock.get("of_periodic")
    clock_part = f"{clock['messages']:,} messages" + (f" ({share:.1%} of periodic{label})" if share is not None
                                                       else (f" ({label[2:]})" if label else ""))
    return (f"control plane: {control['messages']:,} state messages{_share(control.get('of_periodic'))}; "
            f"clock plane: {clock_part}")


def kernel_summary(traffic: dict) -> str:
    """``2,301,338 B on the wire (control 1,022,078, clock 1,279,260)``, or "" if unmeasured."""
    total = traffic.get("kernel_bytes")
    if total is None:
        return ""
    planes = traffic.get("planes") or {}
    parts = [f"{p} {planes[p]['kernel_bytes']:,}" for p in ("control", "clock")
             if isinstance(planes.get(p), dict) and planes[p].get("kernel_bytes") is not None]
    return f"{total:,} B on the wire" + (f" ({', '.join(parts)})" if parts else "")
