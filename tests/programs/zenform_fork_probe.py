"""A probe run as an agent process's target (tests/runtime/launch/test_forkserver.py): it reports
what the process inherited. Imports nothing but the standard library, so that what it sees
in ``sys.modules`` came from the process's start (the fork server's preload), not from it."""

from __future__ import annotations

import os
import sys


def probe(conn, name: str) -> None:
    zenoh_at_entry = "zenoh" in sys.modules       # first: before anything imports it here
    print(f"probe {name} on stdout", flush=True)
    import multiprocessing as mp
    from multiprocessing import forkserver

    conn.send({"alive_fd": forkserver._forkserver._forkserver_alive_fd,
               "zenoh_at_entry": zenoh_at_entry, "numba": "numba" in sys.modules,
               "kernel": "zenform.agents.kernel" in sys.modules, "env": os.environ.get(name),
               "overloads": len(sys.modules["zenform.agents.kernel"].agent_step.overloads)
               if "zenform.agents.kernel" in sys.modules else 0,
               "ppid": os.getppid(), "method": mp.get_start_method(allow_none=True)})
    conn.close()
