"""The shipped layout in a real viewer: open-source Foxglove Studio (the npm bundle of
@foxglove/studio-base 1.48.0) in headless Chromium, on an example bag and on a live run.

Skipped, saying why, where Chromium, the bundle (npm ci in test/browser) or Playwright is
missing; CI installs all three (.ci/run).
"""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest
import viewer

from huygens_ros.bag.reader import open_bag
from huygens_ros.sim.motion import state_on, unflatten
from huygens_ros.view import scene

# CI installs what they need (.ci/run): there a missing piece is a failure, not a skip.
if viewer.missing() and os.environ.get("CI") == "true":
    raise RuntimeError(f"CI must run the browser tests: {viewer.missing()}")
pytestmark = pytest.mark.skipif(bool(viewer.missing()),
                                reason=f"no browser test here: {viewer.missing()}")

BAG = viewer.REPO / "bags" / "scene_fig4"
RIG = str(Path(sys.executable).parent / "huygens-rig")
SHOWN = re.compile(r"std_msgs/msg/Float64 @\s*([0-9.]+) sec\s*(-?[0-9.e+-]+)")
SHOTS = Path(os.environ.get("HUYGENS_SCREENSHOTS", "")) if os.environ.get(
    "HUYGENS_SCREENSHOTS") else None


def rfc3339(t_ns: int) -> str:
    seconds, ns = divmod(t_ns, 1_000_000_000)
    day = datetime.fromtimestamp(seconds, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S")
    return f"{day}.{ns:09d}Z"


def wait_for(what: str, check: Any, timeout: float, every: float = 0.5) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = check()
        if got:
            return got
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def shown_delay(page: Any) -> tuple[float, float] | None:
    """(message time s, value) the 'Delay now' Raw Messages panel shows, if any."""
    panel = page.locator("[data-testid='panel-mosaic-container']")
    text = (panel.inner_text() if panel.count() else page.inner_text("body")).replace("\n", " ")
    match = SHOWN.search(text)
    return (float(match.group(1)), float(match.group(2))) if match else None


def dismiss_tips(page: Any) -> None:
    """Close the onboarding tooltips a first start shows (as a person would)."""
    for button in page.locator("[aria-label='Dismiss']").all():
        if button.is_visible():
            button.click()


def scene_canvas(page: Any) -> dict[str, float]:
    """The 3D panel's canvas: the largest canvas on the page."""
    boxes = [c.bounding_box() for c in page.locator("canvas").all()]
    boxes = [b for b in boxes if b]
    return max(boxes, key=lambda b: b["width"] * b["height"])


def pixels(page: Any, box: dict[str, float]) -> tuple[Any, float]:
    """The canvas' pixels (RGB array) and CSS pixels per device pixel."""
    import io

    import numpy as np
    from PIL import Image

    png = page.screenshot(clip=box)
    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    return image, box["width"] / image.shape[1]


def classes(image: Any) -> dict[str, Any]:
    """Masks of the scene's colours, as the renderer shades them."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    grey = (abs(r - g) < 10) & (b - r < 20) & (b - r > -5) & (r > 90) & (r < 170)
    # The wall is the one grey band across most of the panel (a tooltip or a border is not).
    band = grey.sum(axis=1) > 0.5 * grey.shape[1]
    return {
        "wall": grey & band[:, None],
        "clock_1": (b > r + 60) & (b > g + 15),  # the palette's blue
        "clock_2": (r > 170) & (g > 80) & (g < 210) & (b < 90) & (r > g + 30),  # its orange
    }


def centre(mask: Any) -> tuple[float, float]:
    """The middle of a bob's pixels (its shading moves a centroid off the middle)."""
    import numpy as np

    ys, xs = np.nonzero(mask)
    assert len(xs) > 30, "colour not found in the scene"
    return (xs.min() + xs.max() + 1) / 2, (ys.min() + ys.max() + 1) / 2


def bag_truth(t_ns: int) -> dict[str, Any]:
    """What the bag says at t: the last delay published, each clock's angle (from its
    exact motion, not from the scene's frames), and the scene's geometry."""
    bag = open_bag(BAG)
    from huygens_ros.ros import cdr

    delay = None
    for _topic, _type, log_ns, raw in bag.messages(["/analyzer/delay"]):
        if log_ns > t_ns:
            break
        delay = (log_ns, cdr.parse_float64(raw))
    angles = {}
    for k in (1, 2):
        for _topic, _type, _log, raw in bag.messages([f"/clock_{k}/motion"]):
            from rclpy.serialization import deserialize_message
            from std_msgs.msg import Float64MultiArray

            arcs = unflatten(list(deserialize_message(raw, Float64MultiArray).data))
            hit = [a for a in arcs if a[0] <= t_ns / 1e9 <= a[1]]
            if hit:
                angles[k] = state_on(hit[0], t_ns / 1e9)[0]
                break
    info = bag.metadata
    fps = info["scene"]["fps"]
    geometry = scene.Geometry.make(2, positions=[0.0], sound_speed=6420.0, rod=0.487,
                                   spacing=0.3)
    return {"delay": delay, "angles": angles, "fps": fps, "geometry": geometry}


def test_a_bag_in_studio_shows_the_bags_values_and_the_pendulums() -> None:
    """(a) bags/scene_fig4 with layouts/huygens.json, at t = 200 s."""
    assert BAG.is_dir(), f"{BAG} missing (make bags)"
    t_ns = 200_000_000_000
    truth = bag_truth(t_ns)
    mcap = next(BAG.glob("*.mcap"))
    started = time.monotonic()
    with viewer.serve({"/bag/": BAG}) as base, viewer.browser_page() as page:
        page.goto(f"{base}/?ds=remote-file&ds.url={base}/bag/{mcap.name}"
                  f"&layoutId=huygens&time={rfc3339(t_ns)}")
        stamp, value = wait_for("the delay panel", lambda: shown_delay(page), 120)
        # The value of the last message at or before t, bit for bit, and its time.
        assert (round(stamp * 1e9), value) == truth["delay"]
        # The 3D panel: the wall and each bob where the clock's exact angle puts it.
        box = scene_canvas(page)

        def drawn() -> Any:
            image, _ = pixels(page, box)
            masks = classes(image)
            return (image, masks) if all(m.sum() > 30 for m in masks.values()) else None

        image, masks = wait_for("the pendulums drawn", drawn, 60)
        if SHOTS:
            dismiss_tips(page)
            page.screenshot(path=str(SHOTS / "foxglove_bag.png"))
        elapsed = time.monotonic() - started
    g = truth["geometry"]
    import numpy as np

    ys, xs = np.nonzero(masks["wall"])
    left, right = xs.min(), xs.max() + 1
    span = max(g.xs) - min(g.xs) + 4 * scene.BOB
    per_m = (right - left) / span
    wall_left = (max(g.xs) + min(g.xs)) / 2 - span / 2
    wall_top = ys.min()
    for k in (1, 2):
        x, y = centre(masks[f"clock_{k}"])
        bx, by, _ = g.bob(k - 1, truth["angles"][k])
        want_x = left + (bx - wall_left) * per_m
        want_y = wall_top + (scene.WALL - by) * per_m
        # A bob's swing from its pivot is L sin q ~ 15 px here; the check is to 3 px.
        assert abs(x - want_x) < 3.0, (k, x, want_x, per_m)
        assert abs(y - want_y) < 3.0, (k, y, want_y)
    print(f"bag test: {elapsed:.1f} s in the browser")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def test_a_live_run_in_studio_shows_values_the_run_published(tmp_path: Path) -> None:
    """(b) `run --live --scene`, recorded: the delay shown changes, and each value shown is
    one the run published (its bag says so)."""
    port = free_port()
    bag = tmp_path / "bag"
    cmd = [RIG, "run", "--config", str(viewer.REPO / "config" / "paper_fig4_eps1.5e-4.yaml"),
           "--periods", "0", "--rate", "8", "--scene", "--live", str(port), "--record", str(bag)]
    rig = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                           start_new_session=True)
    shown: list[tuple[float, float]] = []
    started = time.monotonic()
    try:
        with viewer.serve() as base, viewer.browser_page() as page:
            page.goto(f"{base}/?ds=foxglove-websocket&ds.url=ws://127.0.0.1:{port}"
                      "&layoutId=huygens")
            shown.append(wait_for("a delay shown", lambda: shown_delay(page), 120))
            shown.append(wait_for("another delay shown", lambda: (
                (s := shown_delay(page)) and s[1] != shown[0][1] and s), 60))
            box = scene_canvas(page)
            wait_for("the pendulums drawn", lambda: all(
                m.sum() > 30 for m in classes(pixels(page, box)[0]).values()), 60)
            if SHOTS:
                dismiss_tips(page)
                time.sleep(2)  # a few more frames for the picture
                page.screenshot(path=str(SHOTS / "foxglove_live.png"))
    finally:
        os.killpg(rig.pid, signal.SIGINT)
        _, err = rig.communicate(timeout=60)
    elapsed = time.monotonic() - started
    assert rig.returncode == 130, err[-2000:]
    from huygens_ros.ros import cdr

    published = [cdr.parse_float64(raw) for _t, _ty, _l, raw in
                 open_bag(bag).messages(["/analyzer/delay"])]
    assert all(math.isfinite(v) for _, v in shown)
    assert [v for _, v in shown if v in published] == [v for _, v in shown]
    print(f"live test: {elapsed:.1f} s")
