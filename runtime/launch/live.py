"""The launcher's side of a live rerun recording of a distributed run (``Output.recording``)."""

from __future__ import annotations

import os
import shutil
import tempfile
import warnings

from zenform.runtime.recording.options import RecordingOptions, rerun_face


class LiveRecording:
    """The launcher's side of a live rerun recording: opens its own stream (the blueprint,
    the leader; after the run the formation polygon), tells each agent where to log
    (``agent_options``), and for an ``.rrd`` merges the per-process parts into the file at
    the end. Never raises once rerun is imported."""

    def __init__(self, options: RecordingOptions, scenario, run_id: str):
        rec = rerun_face()
        self.rec, self.options, self.scenario, self.run_id = rec, options, scenario, run_id
        self.rrd = None if options.rrd is None else os.path.abspath(options.rrd)
        self.connect = options.connect
        self.parts_dir = None
        self.stream = None
        try:
            if self.rrd is not None:
                self.parts_dir = tempfile.mkdtemp(prefix=".zenform-rrd-", dir=os.path.dirname(self.rrd) or ".")
                self.stream = rec.open_stream(run_id, rrd=os.path.join(self.parts_dir, "launcher.rrd"))
            elif options.spawn:
                self.stream = rec.open_stream(run_id, spawn=False)
                self.stream.spawn(port=options.port)
                self.connect = f"rerun+http://127.0.0.1:{options.port}/proxy"
            else:
                self.stream = rec.open_stream(run_id, connect=self.connect)
            self.stream.send_recording_name(f"{scenario.name} (distributed {run_id})")
            rec.log_shared(self.stream, scenario, stride=options.density(rec)["stride"])
        except Exception as exc:  # noqa: BLE001
            warnings.warn(f"rerun recording: {type(exc).__name__}: {exc}; the run continues", RuntimeWarning,
                          stacklevel=2)

    def agent_options(self, i: int) -> RecordingOptions | None:
        """Where follower ``i`` logs: its own part file, or the viewer; None if neither opened."""
        if self.parts_dir is not None:
            return self.options.part(rrd=os.path.join(self.parts_dir, f"agent-{i}.rrd"))
        if self.connect is not None:
            return self.options.part(connect=self.connect)
        return None

    def close(self, result) -> dict:
        """Log the parts that need the whole run (``result``; None after a failure), flush,
        and merge an ``.rrd``. Returns {"rrd": FILE} or {"connect": URL} (+ "error")."""
        out: dict = {"rrd": self.rrd} if self.rrd is not None else {"connect": self.connect}
        try:
            if self.stream is not None:
                if result is not None:
                    self.rec.log_shared(self.stream, self.scenario, result,
                                        stride=self.options.density(self.rec)["stride"])
                if self.parts_dir is not None:
                    self.stream.flush()
                else:                       # a viewer that went away must not hold us up
                    self.stream.flush(timeout_sec=3.0)
                self.stream.disconnect()
                self.stream = None
            if self.parts_dir is not None:
                parts = sorted(os.path.join(self.parts_dir, f) for f in os.listdir(self.parts_dir)
                               if f.endswith(".rrd"))
                self.rec.merge_rrd(parts, self.rrd)
                shutil.rmtree(self.parts_dir, ignore_errors=True)
                self.parts_dir = None
        except Exception as exc:  # noqa: BLE001
            out["error"] = f"{type(exc).__name__}: {exc}"
            where = f" (the parts are kept in {self.parts_dir})" if self.parts_dir else ""
            warnings.warn(f"rerun recording: {out['error']}{where}", RuntimeWarning, stacklevel=2)
        return out
