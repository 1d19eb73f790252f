"""Message counts implied by a run's trigger instants and its graph (no transport needed).

A broadcast of follower j reaches every follower i with ``a_ij > 0``. The periodic
baseline broadcasts every tick; the event-triggered saving is their ratio.
"""

from __future__ import annotations

from zenform.agents import graphs
from zenform.agents.scenario import Scenario


def listeners(scenario: Scenario, j: int) -> list[int]:
    """Followers that hear follower j."""
    return list(graphs.listeners(scenario.adjacency, j))


def periodic_baseline(scenario: Scenario, trigger_ticks) -> dict:
    """Event-triggered against periodic message counts (broadcasts and deliveries)."""
    n_ticks, duration = scenario.n_ticks, scenario.time.duration
    sent = [int(len(k)) for k in trigger_ticks]
    fan = [len(listeners(scenario, j)) for j in range(scenario.n_followers)]
    delivered = sum(s * f for s, f in zip(sent, fan))
    periodic = n_ticks * scenario.n_followers
    periodic_delivered = n_ticks * sum(fan)
    return {
        "state_messages_sent": sum(sent),
        "state_messages_delivered": delivered,
        "periodic_baseline_messages": periodic,
        "periodic_baseline_delivered": periodic_delivered,
        "event_to_periodic_ratio": sum(sent) / periodic if periodic else None,
        "state_messages_per_second": sum(sent) / duration,
        "per_agent_sent": sent,
    }
