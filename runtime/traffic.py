"""Traffic accounting of a distributed run: the dict that becomes ``traffic.json``.

Application counts come from the processes themselves: each agent counts the states it
published and, per sender, the states it received and held; the coordinator counts grants
and acknowledgements. Payload bytes are msgpack payload lengths (Zenoh and TCP framing not
included). ``kernel_bytes`` is what the kernel really moved on the router's TCP port: the
sum over the router-side sockets of ``bytes_acked + bytes_received`` from ``ss -tin``,
sampled right after the last tick's acknowledgements (before the histories travel back);
``kernel.total_with_results`` is sampled again after the results arrived, before any
process closed its session. Both include Zenoh framing, session set-up and liveliness, and
any other run sharing the router; ``null`` when the router is not hosted by the launcher.

Fault injection (``runtime/faults.py``): ``state_messages_delivered`` counts what arrived on
the wire; each receiver's ``Inbox`` then dropped ``state_messages_dropped`` of them and held
back ``state_messages_delayed``, both totalled from the agents' own counters.

Rejections (``runtime/codec.py``): every receiver counts, by kind, what arrived on its keys
and was not a valid message of this run (bad tag, garbage, replays, ...): ``rejected``
(totals by kind), ``rejected_by_receiver`` (``coordinator`` and ``agent <i>``) and
``per_agent[i].rejected``. A clean run has ``rejected == {}``.

The periodic baseline (computed, not run): every agent broadcasts at the end of every tick,
``N * n_ticks`` state messages, each delivered to every listener: ``n_links * n_ticks``.
"""

from __future__ import annotations

from zenform.agents.graphs import links
from zenform.runtime import codec


def build_traffic(scenario, run_id: str, agent_counters: dict[int, dict], coordinator: dict,
                  kernel: dict | None) -> dict:
    n = int(scenario.n_followers)
    n_ticks = int(scenario.n_ticks)
    sim_s = n_ticks * float(scenario.time.tick)
    link_list = links(scenario.adjacency)
    per_agent = {}
    per_link = {}
    for i in range(n):
        ac = agent_counters[i]
        per_agent[str(i)] = {
            "state_messages_sent": ac["state_sent"], "state_payload_bytes_sent": ac["state_bytes"],
            "state_messages_delivered": sum(ac["delivered_from"].values()),
            "state_payload_bytes_delivered": sum(ac["delivered_bytes_from"].values()),
            "acks_sent": ac["ack_sent"], "ack_payload_bytes": ac["ack_bytes"],
            "grants_received": ac["grants_received"],
            "state_messages_dropped": int(ac.get("state_dropped", 0)),
            "state_messages_delayed": int(ac.get("state_delayed", 0)),
            "rejected": dict(ac.get("rejected", {})),
            **({"crashed_at_tick": ac["crashed_at_tick"]} if "crashed_at_tick" in ac else {}),
        }
    for j, i in link_list:
        ac = agent_counters[i]
        delivered = int(ac["delivered_from"].get(str(j), 0))
        per_link[f"{j}->{i}"] = {
            "sender": j, "receiver": i,
            "sent": int(agent_counters[j]["state_sent"]),
            "delivered": delivered,
            "payload_bytes": int(ac["delivered_bytes_from"].get(str(j), 0)),
        }
    sent = sum(a["state_messages_sent"] for a in per_agent.values())
    delivered = sum(a["state_messages_delivered"] for a in per_agent.values())
    state_bytes = sum(a["state_payload_bytes_sent"] for a in per_agent.values())
    acks = sum(a["acks_sent"] for a in per_agent.values())
    ack_bytes = sum(a["ack_payload_bytes"] for a in per_agent.values())
    grants = int(coordinator["grants_sent"])
    grant_bytes = int(coordinator["grant_bytes"])
    sync_messages = grants + acks
    sync_bytes = grant_bytes + ack_bytes
    baseline = n * n_ticks
    baseline_delivered = len(link_list) * n_ticks
    typical = codec.state_size(run_id, n - 1, max(n_ticks - 1, 0), n_ticks)
    by_receiver = {"coordinator": dict(coordinator.get("rejected", {}))}
    by_receiver.update({f"agent {i}": per_agent[str(i)]["rejected"] for i in range(n)})
    rejected: dict[str, int] = {}
    for counts in by_receiver.values():
        for kind, v in counts.items():
            rejected[kind] = rejected.get(kind, 0) + int(v)
    rate = (lambda v: v / sim_s) if sim_s > 0 else (lambda v: 0.0)
    return {
        "run_id": run_id,
        "n_followers": n, "n_ticks": n_ticks, "simulated_seconds": sim_s, "links": len(link_list),
        "state_messages_sent": sent,
        "state_messages_delivered": delivered,
        "state_messages_dropped": sum(a["state_messages_dropped"] for a in per_agent.values()),
        "state_messages_delayed": sum(a["state_messages_delayed"] for a in per_agent.values()),
        "state_payload_bytes": state_bytes,
        "state_payload_bytes_delivered": sum(a["state_payload_bytes_delivered"] for a in per_agent.values()),
        "sync_messages": sync_messages,
        "sync_payload_bytes": sync_bytes,
        "sync": {"grants_sent": grants, "grant_payload_bytes": grant_bytes,
                 "grant_deliveries": grants * n, "acks_sent": acks, "ack_payload_bytes": ack_bytes},
        "kernel_bytes": None if kernel is None else kernel["total"],
        "kernel": kernel,
        "periodic_baseline_messages": baseline,
        "periodic_baseline_delivered": baseline_delivered,
        "periodic_baseline_payload_bytes": baseline * typical,
        "event_to_periodic_ratio": sent / baseline if baseline else None,
        "ratio_to_periodic": sent / baseline if baseline else None,
        "delivered_to_periodic_ratio": delivered / baseline_delivered if baseline_delivered else None,
        "saving_vs_periodic": 1.0 - sent / baseline if baseline else None,
        "rates_per_simulated_second": {
            "state_messages_sent": rate(sent), "state_messages_delivered": rate(delivered),
            "state_payload_bytes": rate(state_bytes), "sync_messages": rate(sync_messages),
            "sync_payload_bytes": rate(sync_bytes),
            "periodic_baseline_messages": rate(baseline),
            "kernel_bytes": None if kernel is None else rate(kernel["total"]),
        },
        "rejected": dict(sorted(rejected.items())),
        "rejected_total": sum(rejected.values()),
        "rejected_by_receiver": by_receiver,
        "per_agent": per_agent,
        "per_link": per_link,
    }
