"""rerun's web viewer in a real browser: a run streamed into it shows the swarm.

``rerun --serve-web`` hosts the web viewer and a gRPC proxy on free loopback ports; a short
run is streamed into the proxy, live by every agent process (``zenform run --rerun-connect``)
or from its run directory (``zenform replay --connect``); headless Chromium (software WebGL,
driven by Playwright) opens the viewer and the test waits, with a bound, until the 3-D view
shows each follower's colour and the leader: not the dark loading screen, not an empty grid.
"""

import io
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

import matplotlib.image
import numpy as np
import pytest
import rerun_cli

from zenform.runtime.recording import analytics_off
from zenform.runtime.recording.draw import _palette
from zenform.runtime.transport.zenoh_transport import free_port

PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"
N = 4                                   # the paper's followers
LEADER_RGB = (20, 20, 20)               # recording.py's leader point
# the 3-D view's part of a 1400 x 900 window under zenform's blueprint (3-D view left of the
# plots, 3 : 2, between rerun's source panel and the time panel), as fractions of width, height
VIEW_X, VIEW_Y = (0.16, 0.50), (0.08, 0.75)
COLOUR_TOL = 40                         # per channel: antialiasing and label backgrounds shift colours
# each follower's colour covers 66-520 pixels of the 3-D view here (point, label, trail), the
# leader's ~200; the loading screen and an empty view have none of the followers' colours
MIN_PIXELS = 30
# the loading screen is dark all over; the 3-D view with data is mostly its light background
MIN_LIGHT = 0.5
SERVER_START_S = 30.0                   # rerun's servers listening (well under 1 s here)
# wasm start and data load with software WebGL: ~20 s on this 2-core machine when idle, 60 s
# with eight other jobs on it; the test goes on as soon as the swarm shows
SWARM_WAIT_S = 120.0


def rerun_binary() -> Path:
    """The viewer binary itself: the ``rerun`` entry script runs it as a child, which killing
    the script would leave behind."""
    return Path(rerun_cli.__file__).resolve().parent / "rerun"


def wait_listening(ports, proc, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    pending = list(ports)
    while pending:
        assert proc.poll() is None, f"rerun exited with {proc.returncode}"
        with socket.socket() as s:
            s.settimeout(0.5)
            if s.connect_ex(("127.0.0.1", pending[0])) == 0:
                pending.pop(0)
                continue
        assert time.monotonic() < deadline, f"rerun not listening on {pending} after {timeout} s"
        time.sleep(0.1)


@pytest.fixture
def web_viewer(reaped, tmp_path):
    """``(proxy_url, page_url)`` of a fresh ``rerun --serve-web`` on free loopback ports."""
    analytics_off()                     # rerun reads its opt-out from the config file
    grpc = free_port()
    web = free_port()
    while web == grpc:
        web = free_port()
    with open(tmp_path / "rerun.log", "wb") as log:
        proc = reaped(subprocess.Popen([str(rerun_binary()), "--serve-web", "--bind", "127.0.0.1",
                                        "--port", str(grpc), "--web-viewer-port", str(web)],
                                       stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT))
    wait_listening([grpc, web], proc, SERVER_START_S)
    proxy = f"rerun+http://127.0.0.1:{grpc}/proxy"
    return proxy, f"http://127.0.0.1:{web}/?url={quote(proxy, safe='')}"


def zenform(*args) -> None:
    out = subprocess.run([sys.executable, "-m", "zenform", *map(str, args)], stdin=subprocess.DEVNULL,
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr


def stream_live(proxy: str, out: Path) -> None:
    zenform("run", PAPER, "--set", "time.duration=1", "--no-figures", "--out", out, "--rerun-connect", proxy)


def stream_replay(proxy: str, out: Path) -> None:
    zenform("sim", PAPER, "--set", "time.duration=1", "--no-figures", "--out", out)
    zenform("replay", out, "--connect", proxy)


def swarm_pixels(rgb: np.ndarray) -> dict[str, float]:
    """In the 3-D view's area of an (H, W, 3) uint8 screenshot: the pixels of each follower's
    colour and of the leader's, and the share of light (background) pixels."""
    h, w = rgb.shape[:2]
    view = rgb[int(VIEW_Y[0] * h):int(VIEW_Y[1] * h), int(VIEW_X[0] * w):int(VIEW_X[1] * w)].astype(int)

    def near(colour) -> int:
        return int(np.sum(np.abs(view - np.asarray(colour, dtype=int)).max(axis=-1) <= COLOUR_TOL))

    counts: dict[str, float] = {f"follower {i}": near(c) for i, c in enumerate(_palette(N))}
    counts["leader"] = near(LEADER_RGB)
    counts["light"] = float(np.mean(view.min(axis=-1) >= 200))
    return counts


def shows_swarm(counts: dict[str, float]) -> bool:
    return counts["light"] >= MIN_LIGHT and all(v >= MIN_PIXELS for k, v in counts.items() if k != "light")


def decode_png(png: bytes) -> np.ndarray:
    return (matplotlib.image.imread(io.BytesIO(png), format="png")[..., :3] * 255).round().astype(np.uint8)


def test_swarm_check_rejects_a_dark_loading_screen_and_an_empty_view():
    loading = np.full((900, 1400, 3), 13, dtype=np.uint8)
    empty = np.full((900, 1400, 3), 255, dtype=np.uint8)
    empty[::40] = 230                                   # the grid's faint lines
    assert not shows_swarm(swarm_pixels(loading)) and not shows_swarm(swarm_pixels(empty))
    swarm = empty.copy()
    for k, colour in enumerate([*_palette(N), LEADER_RGB]):
        swarm[300 + 20 * k:310 + 20 * k, 400:410] = colour   # a 10 x 10 point each
    assert shows_swarm(swarm_pixels(swarm))
    swarm[300:310, 400:410] = 255                      # follower 0 missing
    assert not shows_swarm(swarm_pixels(swarm))


# live: what a user watching a distributed run sees; replay (the same check for ``zenform
# replay``) takes another ~25 s of browser start, so it runs with ``-m slow``
@pytest.mark.parametrize("stream", [pytest.param(stream_live, id="live", marks=pytest.mark.zenoh),
                                    pytest.param(stream_replay, id="replay", marks=pytest.mark.slow)])
def test_web_viewer_shows_the_streamed_swarm(stream, web_viewer, webgl_page, tmp_path):
    proxy, url = web_viewer
    stream(proxy, tmp_path / "run")     # the proxy keeps it all for a viewer that connects later
    webgl_page.goto(url, timeout=SWARM_WAIT_S * 1000)
    deadline = time.monotonic() + SWARM_WAIT_S
    while True:
        remaining_ms = max(1000.0, (deadline - time.monotonic()) * 1000)
        png = webgl_page.screenshot(timeout=remaining_ms)
        counts = swarm_pixels(decode_png(png))
        if shows_swarm(counts) or time.monotonic() > deadline:
            break
        webgl_page.wait_for_timeout(1000)
    (tmp_path / "viewer.png").write_bytes(png)
    assert shows_swarm(counts), (f"no swarm in the 3-D view after {SWARM_WAIT_S} s: {counts}; "
                                 f"see {tmp_path / 'viewer.png'}")
