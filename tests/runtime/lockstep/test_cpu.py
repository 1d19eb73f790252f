"""runtime/lockstep/cpu.py: a process's CPU split into the calling thread and all the others."""

from __future__ import annotations

import sys
import threading
import time

import pytest

from zenform.runtime.lockstep import cpu

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc/self/task")


def _spin(seconds: float) -> None:
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass


def test_work_on_another_thread_counts_as_other():
    spun, release = threading.Event(), threading.Event()

    def worker():
        _spin(0.3)
        spun.set()
        release.wait(30)          # stay alive: an ended thread leaves /proc/self/task

    start = cpu.thread_split()
    t = threading.Thread(target=worker)
    t.start()
    try:
        assert spun.wait(30)
        split = cpu.since(start)
    finally:
        release.set()
        t.join(30)
    # clock ticks are 10 ms: the worker shows (nearly) its 0.3 s; this thread only waited
    assert split["cpu_other_s"] >= 0.2
    assert split["cpu_main_s"] < 0.2


def test_work_on_this_thread_counts_as_main():
    start = cpu.thread_split()
    _spin(0.3)
    split = cpu.since(start)
    assert split["cpu_main_s"] >= 0.2


def test_since_without_a_start_is_empty():
    assert cpu.since(None) == {}
