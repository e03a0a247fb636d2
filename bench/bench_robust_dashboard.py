"""Benchmark: does a robust map slow the sliders? (issue 11: "within 2x").

Starts the real server and Chromium (as ``bench_dashboard.py``), measures the latency of
a position-Kp change in one tab (input event to the metrics cell showing the value
``sim`` computes), then starts a robust performance map (the worst case over an
uncertainty box, many thousands of simulations) in a second tab and measures the
same changes in the first tab while the map runs. Reports medians and the ratio.

    python bench/bench_robust_dashboard.py [--changes 20] [--n 40] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_dashboard import VIEWPORT, expected, measure, open_tab  # noqa: E402

from tests.support.browser import Server, chromium, chromium_path  # noqa: E402


def _row_input(page, label: str):
    return page.locator("label", has_text=label).first.locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]").locator(
        "input:not([type=hidden])").first


def start_robust_map(page, n: int) -> None:
    """In ``page``: a mass and supply box, then the worst-case map of ``n`` x ``n`` cells."""
    page.get_by_text("Uncertainty", exact=True).first.click()
    _row_input(page, "Row 1 key").wait_for(state="visible", timeout=60_000)
    page.get_by_role("button", name="Add preset").click()  # battery 10.8-12.6 V
    page.locator("#ot-uncertainty", has_text="samples").wait_for(timeout=120_000)
    page.get_by_role("tab", name="Map").click()
    box = _row_input(page, "Cells per axis")
    box.fill(str(n))
    box.press("Enter")
    page.locator("label", has_text="Worst case over the Uncertainty box").first.click()
    page.get_by_role("button", name="Compute map").click()
    page.locator("#ot-perfmap", has_text="Computing").wait_for(timeout=60_000)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--changes", type=int, default=20)
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if chromium_path() == "":
        print("no Chromium found (apt-get install chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    kps = [40.0 + 2.5 * i for i in range(args.changes)]
    busy_kps = [kp + 1.25 for kp in kps]  # other values: each one is a change
    want = {kp: expected(kp) for kp in kps + busy_kps}
    server = Server()
    out: dict[str, float | int | bool] = {"changes": args.changes, "n": args.n}
    try:
        with sync_playwright() as p, chromium(p) as browser:
            page = open_tab(browser.new_context(viewport=VIEWPORT), server.url)
            measure(page, 61.0, expected(61.0))  # warm up
            quiet = [measure(page, kp, want[kp]) for kp in kps]
            other = browser.new_context(viewport=VIEWPORT).new_page()
            other.goto(server.url)
            other.wait_for_selector('[data-metric="x.overshoot_pct"]', timeout=120_000)
            start_robust_map(other, args.n)
            t0 = time.monotonic()
            busy = []  # only the changes made while the map was still computing
            for kp in busy_kps:
                if other.locator("#ot-perfmap", has_text="Computing").count() == 0:
                    break
                busy.append(measure(page, kp, want[kp]))
            elapsed = time.monotonic() - t0
            other.locator("#ot-perfmap[data-meets]").wait_for(timeout=600_000)
            out["map_s_after_changes"] = time.monotonic() - t0
    finally:
        server.stop()
    out["quiet_median_ms"] = statistics.median(quiet) * 1e3
    if not busy:
        print("the map finished before the first change: raise --n", file=sys.stderr)
        return 1
    out["busy_median_ms"] = statistics.median(busy) * 1e3
    out["ratio"] = out["busy_median_ms"] / out["quiet_median_ms"]
    out["busy_changes"] = len(busy)
    out["changes_s"] = elapsed
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"position-Kp change -> metrics shown, {args.changes} changes, real Chromium:")
    print(f"  quiet:                    median {out['quiet_median_ms']:7.1f} ms")
    print(f"  while a robust map runs:  median {out['busy_median_ms']:7.1f} ms   "
          f"ratio {out['ratio']:.2f} (target <= 2)")
    print(f"  {len(busy)} changes made while the map was computing ({elapsed:.1f} s); the map "
          f"finished {out['map_s_after_changes']:.1f} s after they began")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
