"""Rerun recordings of a run: a finished run directory replayed in bulk, and live agent ticks.

The public face of five modules: ``rerun_analytics`` (the usage-analytics opt-out, written
before rerun is imported), ``rerun_stream`` (ids, streams, the blueprint, merging parts),
``rerun_draw`` (what a law's history is drawn as, and rerun's array shapes),
``rerun_replay`` (``log_run``, ``replay_run``) and ``rerun_live`` (``AgentRecorder`` in each
agent process, ``log_shared`` in the launcher).

Everything is on one ``sim_time`` timeline (a duration: sample k at k * tick; a broadcast at
the end of tick k is shown at (k + 1) * tick, with the state it carried). Entities:

```
world/leader                  Points3D, the leader             (every ``stride``-th sample)
world/leader/path             LineStrips3D, static: the leader's whole path
world/followers/{i}           Points3D, follower i             (every ``stride``-th sample)
world/followers/{i}/trail     LineStrips3D: its last ``trail`` seconds, fading into the past
world/desired/{i}             Points3D: x_0 + sigma_i, where follower i should be
world/formation               LineStrips3D: the polygon in formation-angle order, actual and desired
world/broadcasts/{j}          Arrows3D: sender j to each listener, at the tick it was sent
plots/error/{i}               Scalars (x, y, z) of x_i - x_0 - sigma_i, every sample
plots/u/{i}                   Scalars (x, y, z) of the control input, every sample
plots/trigger_interval/{i}    Scalars marker per broadcast: time since the previous one (s)
events/triggers               TextLog, one row per broadcast (every one, never downsampled)
```

A plug-in law (``[agent] class``) is drawn from what its history has: ``world/followers``
from an ``"x"`` entry of width 1-3 (padded to 3-D with zeros; a 1-D state lies on a line),
``plots/{name}/{i}`` for every other entry (and a 1-D ``x``), one line per component; the
leader, ``world/desired`` and ``world/formation`` only when the scenario has them.

With ``SWARM_THRESHOLD`` (16) or more followers the per-agent entities would slow the viewer,
so the swarm is batched: ``world/swarm`` (+ ``/trail``), ``world/swarm_desired``,
``world/broadcasts`` (all senders), ``plots/error_norm`` and ``plots/u_norm`` (one series per
follower in one entity), ``plots/broadcasts_per_tick``; ``events/triggers`` stays one row per
broadcast.

Analytics: rerun's viewer and SDK send usage analytics unless their config file says no
(what ``rerun analytics disable`` writes). Importing this module writes that opt-out before
rerun is imported (``analytics_off``), so every process of ours that records, and every
viewer it spawns, stays off the network.
"""

from __future__ import annotations

# rerun_stream first: it turns the analytics off before it imports rerun
from zenform.runtime.recording.stream import (APPLICATION_ID, DEFAULT_STRIDE, DEFAULT_TRAIL, MERGE_TIMEOUT,
                                          SWARM_THRESHOLD, TIMELINE, TRAIL_SEGMENTS, default_blueprint, merge_rrd,
                                          open_stream, recording_id_for, swarm_mode)
from zenform.agents.formation import polygon_order
from zenform.runtime.recording.analytics import _analytics_paths, analytics_off  # noqa: F401  (the tests read the private)
from zenform.runtime.recording.draw import _palette  # noqa: F401  (tests/runtime/recording/test_web_viewer.py reads it)
from zenform.runtime.recording.live import AgentRecorder, log_shared
from zenform.runtime.recording.replay import log_run, replay_run

__all__ = ["APPLICATION_ID", "AgentRecorder", "DEFAULT_STRIDE", "DEFAULT_TRAIL", "MERGE_TIMEOUT", "SWARM_THRESHOLD",
           "TIMELINE", "TRAIL_SEGMENTS", "analytics_off", "default_blueprint", "log_run", "log_shared", "merge_rrd",
           "open_stream", "polygon_order", "recording_id_for", "replay_run", "swarm_mode"]
