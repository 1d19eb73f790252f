"""Traffic accounting of a distributed run: the dict that becomes ``traffic.json``.

``build_traffic`` combines the processes' own counts (each agent's States sent and received,
the coordinator's grants and acknowledgements), the kernel's TCP byte counts on the hosted
sockets, the rejections by kind and the periodic baseline. It splits the counts by plane
(``TRAFFIC_VERSION`` 2). Every key and what it counts: docs/wire-format.md, "Traffic
accounting".
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

from zenform.agents.graphs import links
from zenform.runtime.wire import codec

#: ``traffic.json``'s layout: 2 added ``planes`` and the offered/accepted counts; 3 dropped
#: ``state_messages_delivered``, version 1's name of ``state_messages_offered``
TRAFFIC_VERSION = 3
#: a count's name in older ``traffic.json`` files -> its name now (``read_traffic``)
OLD_NAMES = {"state_messages_delivered": "state_messages_offered"}


def _present(counters) -> dict:
    """The fields of a counters dataclass in field order, those still None left out."""
    return {f.name: v for f in fields(counters) if (v := getattr(counters, f.name)) is not None}


def _known(cls, d: Mapping) -> dict:
    """The entries of ``d`` that are fields of ``cls`` (other keys are not counts)."""
    names = {f.name for f in fields(cls)}
    return {k: v for k, v in d.items() if k in names}


@dataclass
class AgentCounters:
    """What one agent node counts; ``as_dict()`` is its ``Result.counters`` on the wire.

    Payload bytes are msgpack lengths. ``delivered_from[j]``, ``delivered_bytes_from[j]``:
    neighbour j's States taken off the wire and handed to the receiver (str keys on the
    wire). The fields after ``host`` are taken at the end (``finish.final_counts``) and left
    out of ``as_dict()`` while None: the CPU split (Linux), the fault schedule's drops,
    delays and events, a crash tick, the late ticks of a paced run, the codec's rejections
    and the last tick.
    """

    state_sent: int = 0
    state_bytes: int = 0
    ack_sent: int = 0
    ack_bytes: int = 0
    note_sent: int = 0
    grants_received: int = 0
    delivered_from: dict[int, int] = field(default_factory=dict)
    delivered_bytes_from: dict[int, int] = field(default_factory=dict)
    wait_s: float = 0.0
    compute_s: float = 0.0
    send_s: float = 0.0
    pace_wait_s: float = 0.0
    pid: int = 0
    host: str = ""
    cpu_main_s: float | None = None
    cpu_other_s: float | None = None
    state_dropped: int | None = None
    state_delayed: int | None = None
    fault_events: list[int] | None = None
    crashed_at_tick: int | None = None
    pace_late: dict | None = None
    rejected: dict[str, int] | None = None
    last_tick: int | None = None
    mates: list[int] | None = None       # the neighbours in its own process (scale mode: one session)

    @classmethod
    def for_neighbours(cls, nbrs, *, pid: int, host: str) -> AgentCounters:
        """Zero counts for a node hearing ``nbrs``, in process ``pid`` on ``host``."""
        return cls(delivered_from={j: 0 for j in nbrs}, delivered_bytes_from={j: 0 for j in nbrs},
                   pid=pid, host=host)

    def delivered(self, j: int, nbytes: int) -> None:
        """One State of neighbour j (``nbytes`` of payload) handed to the receiver."""
        self.delivered_from[j] += 1
        self.delivered_bytes_from[j] += nbytes

    def as_dict(self) -> dict:
        """The wire form: the fields in order, those still None left out, str neighbour keys."""
        d = _present(self)
        d["delivered_from"] = {str(j): v for j, v in self.delivered_from.items()}
        d["delivered_bytes_from"] = {str(j): v for j, v in self.delivered_bytes_from.items()}
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> AgentCounters:
        """The counters of a decoded ``Result`` (keys that are not counts ignored)."""
        c = cls(**_known(cls, d))
        c.delivered_from = {int(j): v for j, v in c.delivered_from.items()}
        c.delivered_bytes_from = {int(j): v for j, v in c.delivered_bytes_from.items()}
        return c


@dataclass
class CoordinatorCounters:
    """What the coordinator counts of the clock plane (and the States the acks account
    for); ``as_dict()`` is ``CoordinatorReport.counters``. ``sync``: the clock it kept. The
    fields after ``ticks_s`` are left out of ``as_dict()`` while None: the pace and its late
    ticks (a paced run), the CPU split (Linux), the Grant(n_ticks) that releases the Results
    under neighbour sync (``collects_sent``), the crashes and the codec's rejections."""

    grants_sent: int = 0
    grant_bytes: int = 0
    grant_deliveries: int = 0
    acks_received: int = 0
    ack_bytes: int = 0
    state_messages: int = 0
    state_bytes: int = 0
    stops_sent: int = 0
    sync: str | None = None
    wait_s: float = 0.0
    startup_s: float = 0.0
    ticks_s: float = 0.0
    pace: dict | None = None
    pace_late: dict | None = None
    cpu_main_s: float | None = None
    cpu_other_s: float | None = None
    collects_sent: int | None = None
    crashed: list[dict] | None = None
    rejected: dict[str, int] | None = None

    def as_dict(self) -> dict:
        """The fields in order, those still None left out."""
        return _present(self)

    @classmethod
    def from_dict(cls, d: Mapping) -> CoordinatorCounters:
        return cls(**_known(cls, d))


def _agent_entry(ac: AgentCounters) -> dict:
    """One agent's own counters, as ``per_agent[i]``."""
    offered = sum(ac.delivered_from.values())
    dropped = int(ac.state_dropped or 0)
    in_process = sum(ac.delivered_from.get(j, 0) for j in ac.mates or ())
    return {
        "state_messages_sent": ac.state_sent, "state_payload_bytes_sent": ac.state_bytes,
        "state_messages_offered": offered, "state_messages_accepted": offered - dropped,
        "state_payload_bytes_delivered": sum(ac.delivered_bytes_from.values()),
        "acks_sent": ac.ack_sent, "ack_payload_bytes": ac.ack_bytes,
        "tick_notes_sent": int(ac.note_sent),
        "grants_received": ac.grants_received,
        "state_messages_dropped": dropped,
        "state_messages_delayed": int(ac.state_delayed or 0),
        "rejected": dict(ac.rejected or {}),
        # publisher and subscriber in one process (its shared session) or in two (a socket between)
        "state_messages_in_process": in_process, "state_messages_over_socket": offered - in_process,
        **({"crashed_at_tick": ac.crashed_at_tick} if ac.crashed_at_tick is not None else {}),
    }


def _per_link(link_list, agent_counters: dict[int, AgentCounters]) -> dict:
    out = {}
    for j, i in link_list:
        ac = agent_counters[i]
        out[f"{j}->{i}"] = {
            "sender": j, "receiver": i,
            "sent": int(agent_counters[j].state_sent),
            "delivered": int(ac.delivered_from.get(j, 0)),
            "payload_bytes": int(ac.delivered_bytes_from.get(j, 0)),
        }
    return out


def _rejections(per_agent: dict, coordinator: CoordinatorCounters) -> dict:
    by_receiver = {"coordinator": dict(coordinator.rejected or {})}
    by_receiver.update({f"agent {i}": a["rejected"] for i, a in per_agent.items()})
    rejected: dict[str, int] = {}
    for counts in by_receiver.values():
        for kind, v in counts.items():
            rejected[kind] = rejected.get(kind, 0) + int(v)
    return {"rejected": dict(sorted(rejected.items())), "rejected_total": sum(rejected.values()),
            "rejected_by_receiver": by_receiver}


def _kernel_of(kernel: dict | None, plane: str) -> tuple[int | None, int | None]:
    """A plane's kernel bytes after the ticks and with the results (None: not measured)."""
    part = None if kernel is None else kernel.get("planes", {}).get(plane)
    if part is None:
        return None, None
    return part["total"], part.get("total_with_results")


def _planes(totals: dict, coordinator: CoordinatorCounters, n_results: int, kernel: dict | None) -> dict:
    """``planes``: what each plane carried (its own kernel bytes when measured)."""
    ck, ck_end = _kernel_of(kernel, "control")
    kk, kk_end = _kernel_of(kernel, "clock")
    notes = totals["tick_notes"]
    return {
        "control": {"messages": totals["sent"], "payload_bytes": totals["state_bytes"],
                    "deliveries": totals["offered"], "delivered_payload_bytes": totals["offered_bytes"],
                    "of_periodic": totals["ratio"], "kernel_bytes": ck, "kernel_bytes_with_results": ck_end},
        "clock": {"sync": coordinator.sync, "messages": totals["grants"] + totals["acks"],
                  "payload_bytes": totals["grant_bytes"] + totals["ack_bytes"],
                  "grants": totals["grants"], "acks": totals["acks"] - notes, "tick_notes": notes,
                  "of_periodic": ((totals["grants"] + totals["acks"]) / totals["baseline"]
                                  if totals["baseline"] else None),
                  "kernel_bytes": kk, "kernel_bytes_with_results": kk_end,
                  "admin": {"results": n_results, "stops": int(coordinator.stops_sent),
                            "collects": int(coordinator.collects_sent or 0)}},
    }


def _totals(per_agent: dict, coordinator: CoordinatorCounters, baseline: int) -> dict:
    def total(key):
        return sum(a[key] for a in per_agent.values())
    sent = total("state_messages_sent")
    return {"sent": sent, "offered": total("state_messages_offered"),
            "accepted": total("state_messages_accepted"),
            "state_bytes": total("state_payload_bytes_sent"),
            "offered_bytes": total("state_payload_bytes_delivered"),
            "acks": total("acks_sent"), "ack_bytes": total("ack_payload_bytes"),
            "tick_notes": total("tick_notes_sent"),
            "dropped": total("state_messages_dropped"), "delayed": total("state_messages_delayed"),
            "grants": int(coordinator.grants_sent), "grant_bytes": int(coordinator.grant_bytes),
            "baseline": baseline, "ratio": sent / baseline if baseline else None}


def build_traffic(scenario, run_id: str, agent_counters: Mapping[int, Mapping], coordinator: Mapping,
                  kernel: dict | None) -> dict:
    """``traffic.json`` from every agent's counters (``Result.counters``), the coordinator's
    (``CoordinatorReport.counters``) and the kernel's."""
    agents = {i: AgentCounters.from_dict(c) for i, c in agent_counters.items()}
    coord = CoordinatorCounters.from_dict(coordinator)
    n, n_ticks = int(scenario.n_followers), int(scenario.n_ticks)
    sim_s = n_ticks * float(scenario.time.tick)
    link_list = links(scenario.adjacency)
    per_agent = {str(i): _agent_entry(agents[i]) for i in range(n)}
    baseline, baseline_delivered = n * n_ticks, len(link_list) * n_ticks
    t = _totals(per_agent, coord, baseline)
    sync_messages, sync_bytes = t["grants"] + t["acks"], t["grant_bytes"] + t["ack_bytes"]
    planes = _planes(t, coord, len(agents), kernel)
    typical = codec.state_size(run_id, n - 1, max(n_ticks - 1, 0), n_ticks)
    rate = (lambda v: v / sim_s) if sim_s > 0 else (lambda v: 0.0)
    return {
        "traffic_version": TRAFFIC_VERSION, "run_id": run_id,
        "n_followers": n, "n_ticks": n_ticks, "simulated_seconds": sim_s, "links": len(link_list),
        "planes": planes,
        "state_messages_sent": t["sent"],
        "state_messages_offered": t["offered"], "state_messages_accepted": t["accepted"],
        "state_messages_dropped": t["dropped"], "state_messages_delayed": t["delayed"],
        "state_messages_in_process": sum(a["state_messages_in_process"] for a in per_agent.values()),
        "state_messages_over_socket": sum(a["state_messages_over_socket"] for a in per_agent.values()),
        "state_payload_bytes": t["state_bytes"], "state_payload_bytes_delivered": t["offered_bytes"],
        "sync_messages": sync_messages, "sync_payload_bytes": sync_bytes,
        "sync": {"grants_sent": t["grants"], "grant_payload_bytes": t["grant_bytes"],
                 "grant_deliveries": t["grants"] * n, "acks_sent": t["acks"],
                 "tick_notes_sent": t["tick_notes"], "ack_payload_bytes": t["ack_bytes"]},
        "kernel_bytes": None if kernel is None else kernel["total"],
        "kernel": None if kernel is None else {k: v for k, v in kernel.items() if k != "planes"},
        "periodic_baseline_messages": baseline,
        "periodic_baseline_delivered": baseline_delivered,
        "periodic_baseline_payload_bytes": baseline * typical,
        "event_to_periodic_ratio": t["ratio"],
        "delivered_to_periodic_ratio": t["offered"] / baseline_delivered if baseline_delivered else None,
        "saving_vs_periodic": 1.0 - t["sent"] / baseline if baseline else None,
        "rates_per_simulated_second": {
            "state_messages_sent": rate(t["sent"]), "state_messages_offered": rate(t["offered"]),
            "state_payload_bytes": rate(t["state_bytes"]), "sync_messages": rate(sync_messages),
            "sync_payload_bytes": rate(sync_bytes),
            "control_messages": rate(planes["control"]["messages"]),
            "clock_messages": rate(planes["clock"]["messages"]),
            "periodic_baseline_messages": rate(baseline),
            "kernel_bytes": None if kernel is None else rate(kernel["total"]),
        },
        **_rejections(per_agent, coord),
        "per_agent": per_agent,
        "per_link": _per_link(link_list, agents),
    }


def _renamed(d: Mapping) -> dict:
    """``d`` with each old name of ``OLD_NAMES`` under its new one (dropped when both are there)."""
    out = {}
    for k, v in d.items():
        new = OLD_NAMES.get(k)
        if new is None:
            out[k] = v
        elif new not in d:
            out[new] = v
    return out


def read_traffic(traffic: Mapping | None) -> dict | None:
    """A ``traffic.json`` of any version under today's names: the totals, ``per_agent`` and
    ``rates_per_simulated_second`` (``state_messages_delivered`` read as
    ``state_messages_offered``). None stays None."""
    if traffic is None:
        return None
    out = _renamed(traffic)
    if isinstance(out.get("per_agent"), Mapping):
        out["per_agent"] = {i: _renamed(a) if isinstance(a, Mapping) else a for i, a in out["per_agent"].items()}
    if isinstance(out.get("rates_per_simulated_second"), Mapping):
        out["rates_per_simulated_second"] = _renamed(out["rates_per_simulated_second"])
    return out
