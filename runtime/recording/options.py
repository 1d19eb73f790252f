"""Where a run's rerun recording goes and how dense it is, as one frozen value.

Importing this module never imports rerun; ``rerun_face`` does, when a run records.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

#: how long a follower's stream may take to flush to a viewer (a viewer that went away
#: must not hold the agent up); a part file is flushed to the end
VIEWER_FLUSH_S = 3.0


@dataclass(frozen=True)
class RecordingOptions:
    """One rerun recording of a run: exactly one of ``rrd`` (a file; each process writes a
    part, merged into it at the end), ``spawn`` (a viewer started here on ``port``) and
    ``connect`` (an open viewer's ``rerun+http://`` URL); ``stride`` (3-D geometry every
    N-th tick) and ``trail`` (s), None: ``AgentRecorder``'s defaults. ``ValueError`` unless
    exactly one place is given."""

    rrd: str | None = None
    spawn: bool = False
    connect: str | None = None
    port: int = 9876
    stride: int | None = None
    trail: float | None = None

    def __post_init__(self) -> None:
        if sum([self.rrd is not None, bool(self.spawn), self.connect is not None]) != 1:
            raise ValueError("give one of --rerun, --rerun-connect URL and --rrd FILE")
        if self.rrd is not None:
            object.__setattr__(self, "rrd", str(self.rrd))
        if self.stride is not None:
            object.__setattr__(self, "stride", int(self.stride))
        if self.trail is not None:
            object.__setattr__(self, "trail", float(self.trail))

    def part(self, *, rrd: str | None = None, connect: str | None = None) -> RecordingOptions:
        """The same density, written to the part file ``rrd`` or streamed to ``connect``."""
        return replace(self, rrd=rrd, spawn=False, connect=connect)

    def agent_recorder(self, scenario, index: int, run_id: str):
        """Follower ``index``'s ``AgentRecorder`` of run ``run_id`` (this is its part: ``rrd``
        or ``connect``), or None after a warning: a recording never stops a run."""
        try:
            rec = rerun_face()
            stream = rec.open_stream(run_id, rrd=self.rrd, connect=self.connect)
            return rec.AgentRecorder(stream, scenario, index, **self.density(rec),
                                     flush_timeout=None if self.rrd else VIEWER_FLUSH_S)
        except Exception as exc:  # noqa: BLE001 - visualisation never stops a run
            warnings.warn(f"agent {index}: rerun recording disabled: {type(exc).__name__}: {exc}",
                          RuntimeWarning, stacklevel=2)
            return None

    def density(self, rec) -> dict:
        """``stride`` and ``trail``, the recording room's (``rec``) defaults where unset."""
        return {"stride": rec.DEFAULT_STRIDE if self.stride is None else self.stride,
                "trail": rec.DEFAULT_TRAIL if self.trail is None else self.trail}


def rerun_face():
    """The recording room's face (``zenform.runtime.recording``: streams, ``AgentRecorder``,
    ``log_shared``, ``merge_rrd``), which imports rerun with its analytics off."""
    from zenform.runtime import recording  # lazy: rerun (0.5 s) is imported only when a run records

    return recording
