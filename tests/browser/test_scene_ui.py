"""The 3D target gizmo: dropping it re-runs the step to the new target.

Dragging a gizmo in a software-rendered canvas is not something Playwright can aim
reliably, so the drop is delivered the way viser delivers it: the gizmo's pose is set
and its update callbacks run with ``phase == "end"``. Everything after that (the step
sliders following, a new simulation, the metrics in the page) is the real path.
"""

from __future__ import annotations

import math
import threading
import time
from types import SimpleNamespace

import pytest

from tests.support.browser import free_port

from .conftest import wait_ready
from .ui import metric, row

pytestmark = pytest.mark.browser


@pytest.fixture
def in_process(tmp_path):
    from app.server import start

    running = start("127.0.0.1", free_port(), tmp_path)
    yield running.url, running.dashboard
    running.close()


def test_dropping_the_target_gizmo_reruns_the_step(browser, in_process):
    url, dash = in_process
    ctx = browser.new_context(viewport={"width": 1600, "height": 1000})
    page = ctx.new_page()
    page.goto(url)
    wait_ready(page)
    deadline = time.monotonic() + 10
    while not dash.sessions and time.monotonic() < deadline:
        time.sleep(0.05)
    session = next(iter(dash.sessions.values()))
    gizmo = session.scene.target
    old = metric(page, "x.overshoot_pct")
    gizmo.position = (0.8, -0.4, 0.0)
    th = math.radians(-30)
    gizmo.wxyz = (math.cos(th / 2), 0.0, 0.0, math.sin(th / 2))
    event = SimpleNamespace(phase="end", client=None, target=gizmo)
    for cb in list(gizmo._impl_aux.update_cb):
        threading.Thread(target=cb, args=(event,)).start()
    box = row(page, "Target x [m]").locator("input:not([type=hidden])").first
    page.wait_for_function("(el) => el.value === '0.8'", arg=box.element_handle(),
                           timeout=15_000)
    assert row(page, "Target y [m]").locator("input:not([type=hidden])").first \
        .input_value() == "-0.4"
    assert row(page, "Target θ [°]").locator("input:not([type=hidden])").first \
        .input_value() == "-30"
    page.wait_for_function(
        "(old) => document.querySelector('[data-metric=\"x.overshoot_pct\"]')"
        ".getAttribute('data-value') !== old", arg=old, timeout=15_000)
    assert session.current.config.step.target == pytest.approx((0.8, -0.4, th))
    ctx.close()
