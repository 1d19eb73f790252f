"""Traffic accounting of a distributed run: the dict that becomes ``traffic.json``.

Application counts come from the processes themselves: each agent counts the states it
published and, per sender, the states it received and held; the coordinator counts grants
and acknowledgements. Payload bytes are msgpack payload lengths (Zenoh and TCP framing not
included). ``kernel_bytes`` is what the kernel really moved on the hosted TCP ports: the
sum over the listening side's sockets of ``bytes_acked + bytes_received`` from ``ss -tin``,
sampled right after the last tick's acknowledgements (before the histories travel back);
``kernel.total_with_results`` is sampled again after the results arrived, before any
process closed its session. Both include Zenoh framing, session set-up and liveliness, and
any other run sharing the router; ``null`` when the router is not hosted by the launcher.

Planes (``TRAFFIC_VERSION`` 2; ``bus.Planes``): ``planes.control`` is what a deployed swarm
would send, the States; ``planes.clock`` is what only the lock-step simulation needs: grants,
acknowledgements, tick notes and progress acknowledgements (``messages``), with the end of
the run counted apart under ``admin``: one Result per agent, one Stop, and under neighbour
sync the ``Grant(n_ticks)`` that releases the Results (``collects``; the coordinator's clock
counts its own last grant among the ``grants``). Each plane travels
on its own Zenoh sessions and routers (or mesh ports), so its ``kernel_bytes`` is measured
on its own sockets, not apportioned. ``control.messages + clock.messages`` equals
``state_messages_sent + sync_messages``, and likewise for payload bytes.

Receivers (fault injection, ``runtime/network/faults.py``): ``state_messages_offered`` counts the
States taken off the wire and handed to a receiver (one per listening neighbour);
``state_messages_accepted`` those its ``Inbox`` then kept (offered minus
``state_messages_dropped``; ``state_messages_delayed`` of them held back). The version-1 key
``state_messages_delivered`` stays, with the meaning of ``state_messages_offered``.
Version 2 also drops ``ratio_to_periodic``, a copy of ``event_to_periodic_ratio``.

Rejections (``runtime/wire/codec.py``): every receiver counts, by kind, what arrived on its keys
and was not a valid message of this run (bad tag, garbage, replays, ...): ``rejected``
(totals by kind), ``rejected_by_receiver`` (``coordinator`` and ``agent <i>``) and
``per_agent[i].rejected``. A clean run has ``rejected == {}``. The count is of what a
receiver read off its subscriber channels before its counters were taken (an agent's at
its Result, the coordinator's at the Stop), so it is a lower bound on the foreign traffic:
it leaves out what Zenoh dropped before delivery (a flooder's puts use Zenoh's default
``CongestionControl.DROP``) and what still waited, unread, in a channel when the counters
were taken (at most ``transport.CHANNEL_CAPACITY`` = 65,536 per subscriber channel, and
``bus.INBOX_CAPACITY`` per agent inbox; docs/wire-format.md, "Floods").

The periodic baseline (computed, not run): every agent broadcasts at the end of every tick,
``N * n_ticks`` state messages, each delivered to every listener: ``n_links * n_ticks``.
"""

from __future__ import annotations

from zenform.agents.graphs import links
from zenform.runtime.wire import codec

#: ``traffic.json``'s layout: 2 added ``planes`` and the offered/accepted counts
TRAFFIC_VERSION = 2


def _agent_entry(ac: dict) -> dict:
    """One agent's own counters, as ``per_agent[i]``."""
    offered = sum(ac["delivered_from"].values())
    dropped = int(ac.get("state_dropped", 0))
    return {
        "state_messages_sent": ac["state_sent"], "state_payload_bytes_sent": ac["state_bytes"],
        "state_messages_offered": offered, "state_messages_accepted": offered - dropped,
        "state_messages_delivered": offered,
        "state_payload_bytes_delivered": sum(ac["delivered_bytes_from"].values()),
        "acks_sent": ac["ack_sent"], "ack_payload_bytes": ac["ack_bytes"],
        "tick_notes_sent": int(ac.get("note_sent", 0)),
        "grants_received": ac["grants_received"],
        "state_messages_dropped": dropped,
        "state_messages_delayed": int(ac.get("state_delayed", 0)),
        "rejected": dict(ac.get("rejected", {})),
        **({"crashed_at_tick": ac["crashed_at_tick"]} if "crashed_at_tick" in ac else {}),
    }


def _per_link(link_list, agent_counters: dict[int, dict]) -> dict:
    out = {}
    for j, i in link_list:
        ac = agent_counters[i]
        out[f"{j}->{i}"] = {
            "sender": j, "receiver": i,
            "sent": int(agent_counters[j]["state_sent"]),
            "delivered": int(ac["delivered_from"].get(str(j), 0)),
            "payload_bytes": int(ac["delivered_bytes_from"].get(str(j), 0)),
        }
    return out


def _rejections(per_agent: dict, coordinator: dict) -> dict:
    by_receiver = {"coordinator": dict(coordinator.get("rejected", {}))}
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


def _planes(totals: dict, coordinator: dict, n_results: int, kernel: dict | None) -> dict:
    """``planes``: what each plane carried (its own kernel bytes when measured)."""
    ck, ck_end = _kernel_of(kernel, "control")
    kk, kk_end = _kernel_of(kernel, "clock")
    notes = totals["tick_notes"]
    return {
        "control": {"messages": totals["sent"], "payload_bytes": totals["state_bytes"],
                    "deliveries": totals["offered"], "delivered_payload_bytes": totals["offered_bytes"],
                    "of_periodic": totals["ratio"], "kernel_bytes": ck, "kernel_bytes_with_results": ck_end},
        "clock": {"sync": coordinator.get("sync"), "messages": totals["grants"] + totals["acks"],
                  "payload_bytes": totals["grant_bytes"] + totals["ack_bytes"],
                  "grants": totals["grants"], "acks": totals["acks"] - notes, "tick_notes": notes,
                  "of_periodic": ((totals["grants"] + totals["acks"]) / totals["baseline"]
                                  if totals["baseline"] else None),
                  "kernel_bytes": kk, "kernel_bytes_with_results": kk_end,
                  "admin": {"results": n_results, "stops": int(coordinator.get("stops_sent", 1)),
                            "collects": int(coordinator.get("collects_sent", 0))}},
    }


def _totals(per_agent: dict, coordinator: dict, baseline: int) -> dict:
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
            "grants": int(coordinator["grants_sent"]), "grant_bytes": int(coordinator["grant_bytes"]),
            "baseline": baseline, "ratio": sent / baseline if baseline else None}


def build_traffic(scenario, run_id: str, agent_counters: dict[int, dict], coordinator: dict,
                  kernel: dict | None) -> dict:
    """``traffic.json`` from every agent's counters, the coordinator's and the kernel's."""
    n, n_ticks = int(scenario.n_followers), int(scenario.n_ticks)
    sim_s = n_ticks * float(scenario.time.tick)
    link_list = links(scenario.adjacency)
    per_agent = {str(i): _agent_entry(agent_counters[i]) for i in range(n)}
    baseline, baseline_delivered = n * n_ticks, len(link_list) * n_ticks
    t = _totals(per_agent, coordinator, baseline)
    sync_messages, sync_bytes = t["grants"] + t["acks"], t["grant_bytes"] + t["ack_bytes"]
    planes = _planes(t, coordinator, len(agent_counters), kernel)
    typical = codec.state_size(run_id, n - 1, max(n_ticks - 1, 0), n_ticks)
    rate = (lambda v: v / sim_s) if sim_s > 0 else (lambda v: 0.0)
    return {
        "traffic_version": TRAFFIC_VERSION, "run_id": run_id,
        "n_followers": n, "n_ticks": n_ticks, "simulated_seconds": sim_s, "links": len(link_list),
        "planes": planes,
        "state_messages_sent": t["sent"],
        "state_messages_offered": t["offered"], "state_messages_accepted": t["accepted"],
        "state_messages_delivered": t["offered"],
        "state_messages_dropped": t["dropped"], "state_messages_delayed": t["delayed"],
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
            "state_messages_sent": rate(t["sent"]), "state_messages_delivered": rate(t["offered"]),
            "state_payload_bytes": rate(t["state_bytes"]), "sync_messages": rate(sync_messages),
            "sync_payload_bytes": rate(sync_bytes),
            "control_messages": rate(planes["control"]["messages"]),
            "clock_messages": rate(planes["clock"]["messages"]),
            "periodic_baseline_messages": rate(baseline),
            "kernel_bytes": None if kernel is None else rate(kernel["total"]),
        },
        **_rejections(per_agent, coordinator),
        "per_agent": per_agent,
        "per_link": _per_link(link_list, agent_counters),
    }
