"""Closing the launcher's sessions never replaces a run's outcome (runtime/launch/launcher.py
``Sessions.__exit__``): behind a flooded router Zenoh's close can time out."""

from __future__ import annotations

import pytest

from zenform.runtime.launch.launcher import Sessions


class _Session:
    def __init__(self, fails: bool):
        self.fails, self.closed = fails, False

    def close(self):
        self.closed = True
        if self.fails:
            raise RuntimeError("close operation timed out")


def _topology(*fails: bool) -> Sessions:
    top = object.__new__(Sessions)             # no sessions opened: fakes instead
    *extra, main = [_Session(f) for f in fails]
    top.extra, top.session = extra, main
    return top


def test_a_completed_run_keeps_its_result_and_warns():
    top = _topology(True, False)
    with pytest.warns(RuntimeWarning, match="close operation timed out"):
        with top:
            pass
    assert top.session.closed and all(s.closed for s in top.extra)   # the rest still closed


def test_the_runs_own_error_stays_the_one_raised():
    top = _topology(False, True)
    with pytest.raises(ValueError, match="the run's own") as err:
        with top:
            raise ValueError("the run's own error")
    assert any("close operation timed out" in note for note in err.value.__notes__)
    assert top.session.closed


def test_closes_that_work_say_nothing(recwarn):
    with _topology(False, False):
        pass
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
