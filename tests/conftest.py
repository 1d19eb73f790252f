from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.toml"


@pytest.fixture
def paper_path() -> Path:
    return PAPER


@pytest.fixture
def reaped():
    """``reaped(popen)`` returns the ``subprocess.Popen`` and makes sure that, when the test
    ends however it ends, the process is gone (killed if still running, then waited for)
    and its pipes are closed."""
    procs = []

    def add(proc):
        procs.append(proc)
        return proc

    yield add
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        try:
            proc.wait(timeout=10)
        except Exception:  # noqa: BLE001 - nothing more to do for it
            pass
        for pipe in (proc.stdin, proc.stdout, proc.stderr):
            if pipe is not None:
                pipe.close()
