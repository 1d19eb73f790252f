import shutil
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


# ----------------------------------------------------------------------------- headless Chromium

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
# every host name but loopback resolves to nothing, so neither a page nor the browser itself
# reaches anything but servers on 127.0.0.1
LOOPBACK_ONLY = "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE localhost, EXCLUDE 127.0.0.1"
# WebGL through ANGLE's software rasteriser (SwiftShader): no GPU, no display
WEBGL_FLAGS = ("--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--ignore-gpu-blocklist")


def chromium_binary() -> str | None:
    """The first Chromium (or Chrome) on PATH, or None. CI installs Debian's ``chromium``."""
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture
def chromium() -> str:
    """The Chromium binary; the test is skipped where there is none."""
    path = chromium_binary()
    if path is None:
        pytest.skip("no chromium binary installed (Debian: apt-get install chromium)")
    return path


@pytest.fixture
def webgl_page(chromium):
    """A Playwright page (1400 x 900) in headless Chromium with software WebGL, loopback only.

    Playwright drives the system Chromium (its own browser download is never used); the
    browser and Playwright's driver are closed when the test ends, however it ends."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox", LOOPBACK_ONLY, *WEBGL_FLAGS])
        try:
            yield browser.new_page(viewport={"width": 1400, "height": 900})
        finally:
            browser.close()


def assert_same_run(dist, ref, series: list[str] | None = None) -> None:
    """Two engines' results (``SimResult``) agree bit for bit: every series (NaN where both
    are NaN) and every follower's trigger ticks; ``series`` also pins which entries exist."""
    import numpy as np

    if series is not None:
        assert list(dist.series) == list(ref.series) == series
    for name, arr in ref.series.items():
        assert np.array_equal(dist.series[name], arr, equal_nan=True), name
    assert [list(k) for k in dist.trigger_ticks] == [list(k) for k in ref.trigger_ticks]


def short_sim_run(tmp_path_factory, name: str, duration: float) -> Path:
    """A fresh ``zenform sim`` run directory of the paper scenario, ``duration`` s, no figures
    (each test module makes its own, so that no module depends on what another writes)."""
    from typer.testing import CliRunner

    from zenform.cli.main import app

    out = tmp_path_factory.mktemp(name) / "run"
    r = CliRunner().invoke(app, ["sim", str(PAPER), "--set", f"time.duration={duration}", "--no-figures",
                                 "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out
