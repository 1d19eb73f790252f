"""The launcher's side of a live rerun recording of a distributed run (``recording=``)."""

from __future__ import annotations

import os


class LiveRecording:
    """The launcher's side of a live rerun recording: opens its own stream (the blueprint,
    the leader; after the run the formation polygon), tells each agent where to log, and for
    an ``.rrd`` merges the per-process parts into the file at the end. Never raises."""

    def __init__(self, recording: dict, scenario, run_id: str):
        import tempfile
        import warnings

        from zenform.runtime import recording as rec_mod  # analytics off, then rerun

        self.mod, self.scenario, self.run_id = rec_mod, scenario, run_id
        self.options = {k: recording[k] for k in ("stride", "trail") if recording.get(k) is not None}
        self.rrd = recording.get("rrd")
        self.parts_dir = None
        self.connect = recording.get("connect")
        self.stream = None
        try:
            if self.rrd is not None:
                out = os.path.abspath(str(self.rrd))
                self.rrd = out
                self.parts_dir = tempfile.mkdtemp(prefix=".zenform-rrd-", dir=os.path.dirname(out) or ".")
                self.stream = rec_mod.open_stream(run_id, rrd=os.path.join(self.parts_dir, "launcher.rrd"))
            elif recording.get("spawn"):
                port = int(recording.get("port", 9876))
                self.stream = rec_mod.open_stream(run_id, spawn=False)
                self.stream.spawn(port=port)
                self.connect = f"rerun+http://127.0.0.1:{port}/proxy"
            else:
                self.stream = rec_mod.open_stream(run_id, connect=self.connect)
            self.stream.send_recording_name(f"{getattr(scenario, 'name', 'run')} (distributed {run_id})")
            rec_mod.log_shared(self.stream, scenario, stride=int(self.options.get("stride", rec_mod.DEFAULT_STRIDE)))
        except Exception as exc:  # noqa: BLE001
            warnings.warn(f"rerun recording: {type(exc).__name__}: {exc}; the run continues", RuntimeWarning)

    def agent_spec(self, i: int) -> dict | None:
        if self.parts_dir is not None:
            return {"rrd": os.path.join(self.parts_dir, f"agent-{i}.rrd"), **self.options}
        if self.connect is not None:
            return {"connect": self.connect, **self.options}
        return None

    def close(self, result) -> dict:
        """Log the parts that need the whole run (``result``; None after a failure), flush,
        and merge an ``.rrd``. Returns {"rrd": FILE} or {"connect": URL} (+ "error")."""
        import shutil
        import warnings

        out: dict = {"rrd": self.rrd} if self.rrd is not None else {"connect": self.connect}
        try:
            if self.stream is not None:
                if result is not None:
                    self.mod.log_shared(self.stream, self.scenario, result,
                                        stride=int(self.options.get("stride", self.mod.DEFAULT_STRIDE)))
                if self.parts_dir is not None:
                    self.stream.flush()
                else:                       # a viewer that went away must not hold us up
                    self.stream.flush(timeout_sec=3.0)
                self.stream.disconnect()
                self.stream = None
            if self.parts_dir is not None:
                parts = sorted(os.path.join(self.parts_dir, f) for f in os.listdir(self.parts_dir)
                               if f.endswith(".rrd"))
                self.mod.merge_rrd(parts, self.rrd)
                shutil.rmtree(self.parts_dir, ignore_errors=True)
                self.parts_dir = None
        except Exception as exc:  # noqa: BLE001
            out["error"] = f"{type(exc).__name__}: {exc}"
            where = f" (the parts are kept in {self.parts_dir})" if self.parts_dir else ""
            warnings.warn(f"rerun recording: {out['error']}{where}", RuntimeWarning)
        return out
