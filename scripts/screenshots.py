"""Take the dashboard screenshots in ``static/screenshots/`` from the real server.

    python scripts/screenshots.py
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.support.browser import Server, chromium  # noqa: E402


def main() -> int:
    from playwright.sync_api import sync_playwright

    out = ROOT / "static" / "screenshots"
    out.mkdir(parents=True, exist_ok=True)
    server = Server()
    try:
        with sync_playwright() as p, chromium(p) as b:
            pg = b.new_page(viewport={"width": 1600, "height": 1000})
            pg.goto(server.url)
            pg.wait_for_selector('[data-metric="x.overshoot_pct"]', timeout=60_000)
            close = pg.locator(".mantine-Notification-root button")
            if close.count():
                close.first.click()
            pg.wait_for_timeout(5000)  # let the playback finish
            pg.screenshot(path=str(out / "dashboard.png"))
            pg.get_by_role("tab", name="Wheels").click()
            pg.wait_for_timeout(1500)
            pg.screenshot(path=str(out / "wheels.png"))
            pg.get_by_role("tab", name="Tune").click()
            pg.get_by_role("button", name="Run automatic tuning").click()
            pg.get_by_text("trials.", exact=False).first.wait_for(timeout=60_000)
            pg.wait_for_timeout(1500)
            pg.screenshot(path=str(out / "tune.png"))
            pg.get_by_role("tab", name="Analysis").click()
            pg.wait_for_selector("#ot-analysis[data-stable]", timeout=60_000)
            pg.wait_for_timeout(1500)
            pg.screenshot(path=str(out / "analysis.png"))
            b.close()
    finally:
        server.stop()
    print(f"wrote dashboard.png, wheels.png, tune.png and analysis.png in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
