"""Benchmark of the dashboard: gain change in the page to updated metrics on screen.

Starts the real server, opens it in Debian's Chromium through Playwright, and changes
position Kp through the page's number box, ``--changes`` times. Each latency runs, in
the page's own clock, from the ``input`` event of the box to the moment the metrics
cell shows the value this process computes for that Kp with ``sim`` (so a stale or
wrong update is never counted). Then the same with ``--tabs`` tabs open, each changing
its own gains at once. Reports median and 95th percentile.

    python bench/bench_dashboard.py [--changes 30] [--tabs 5] [--json]
    python bench/bench_dashboard.py --baseline /path/to/other/checkout

With ``--baseline`` the one-tab latency is also measured on the server of another
checkout (say the commit before a change), one change on each server in turn with the
same Kp values, so both medians come from the same run and the same machine load.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim import load_preset, simulate, with_gains  # noqa: E402
from tests.support.browser import Server, chromium, chromium_path  # noqa: E402

WATCH = """
([key]) => {
  window.__ot = {t0: null, t1: null, expect: null};
  const box = [...document.querySelectorAll('label')]
      .find(l => l.textContent.replace(/\\s/g, '').startsWith('PositionKp'))
      .closest('.mantine-Flex-root').querySelector('input:not([type=hidden])');
  window.__otBox = box;
  box.addEventListener('input', () => { window.__ot.t0 = performance.now(); }, true);
  new MutationObserver(() => {
    const cell = document.querySelector(`[data-metric="${key}"]`);
    if (cell && window.__ot.t1 === null && window.__ot.t0 !== null &&
        cell.getAttribute('data-value') === window.__ot.expect) {
      window.__ot.t1 = performance.now();
    }
  }).observe(document.body, {subtree: true, childList: true, attributes: true,
                             characterData: true});
}
"""

KEY = "x.overshoot_pct"
VIEWPORT = {"width": 1600, "height": 1000}


def expected(kp: float) -> str:
    m = simulate(with_gains(load_preset("robopersia-2005"), "position", kp, 4.0)).metrics["x"]
    return repr(float(m.overshoot_pct))


def arm(page, want: str) -> None:
    """Forget the last latency; the next one ends when the cell shows ``want``."""
    page.evaluate("(v) => { window.__ot.t0 = null; window.__ot.t1 = null; "
                  "window.__ot.expect = v; }", want)


def type_kp(page, kp: float) -> None:
    """Type a Kp and press Enter: the page counts a typed value once it is complete
    (app.panels._widgets.COMMIT_JS replays the box's input event then, which starts
    the clock)."""
    box = page.locator("label", has_text="Position Kp [V/m]").first.locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]").locator(
        "input:not([type=hidden])").first
    box.fill(f"{kp:g}")
    box.press("Enter")


def latency(page, timeout: float = 30.0) -> float:
    """Seconds from the box's input event to the expected metrics, in the page's clock."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        r = page.evaluate("() => window.__ot")
        if r["t1"] is not None and r["t0"] is not None:
            return (r["t1"] - r["t0"]) / 1000.0
        time.sleep(0.005)
    raise RuntimeError(f"the metrics did not update within {timeout:g} s")


def measure(page, kp: float, want: str) -> float:
    arm(page, want)
    type_kp(page, kp)
    return latency(page)


def open_tab(context, url: str):
    page = context.new_page()
    page.goto(url)
    page.wait_for_selector(f'[data-metric="{KEY}"]', timeout=60_000)
    page.evaluate(WATCH, [KEY])
    return page


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, round(q * (len(s) - 1))))]


def one_tab(browser, server, base, kps: list[float], want: dict[float, str]) -> dict:
    """One tab's latencies; with ``base``, a tab on that server too, interleaved (and
    ``base`` stopped afterwards)."""
    out: dict[str, float] = {}
    ctx = browser.new_context(viewport=VIEWPORT)
    page = open_tab(ctx, server.url)
    measure(page, 61.0, expected(61.0))  # warm up
    other = bctx = None
    if base is not None:
        bctx = browser.new_context(viewport=VIEWPORT)
        other = open_tab(bctx, base.url)
        measure(other, 61.0, expected(61.0))
    one, baseline = [], []
    for kp in kps:  # interleaved: both servers see the same load
        one.append(measure(page, kp, want[kp]))
        if other is not None:
            baseline.append(measure(other, kp, want[kp]))
    out["one_tab_median_ms"] = statistics.median(one) * 1e3
    out["one_tab_p95_ms"] = pct(one, 0.95) * 1e3
    if bctx is not None:
        out["baseline_one_tab_median_ms"] = statistics.median(baseline) * 1e3
        out["baseline_one_tab_p95_ms"] = pct(baseline, 0.95) * 1e3
        bctx.close()
        base.stop()
    ctx.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--changes", type=int, default=30)
    ap.add_argument("--tabs", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--baseline", default=None, metavar="TREE",
                    help="also measure the server of the checkout at TREE, interleaved")
    args = ap.parse_args()
    path = chromium_path()
    if path == "":
        print("no Chromium found (apt-get install chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    kps = [40.0 + 2.5 * i for i in range(args.changes)]
    want = {kp: expected(kp) for kp in kps}
    server = Server()
    base = Server(tree=args.baseline) if args.baseline else None
    out: dict[str, float | int] = {"changes": args.changes, "tabs": args.tabs}
    try:
        with sync_playwright() as p, chromium(p) as browser:
            out.update(one_tab(browser, server, base, kps, want))
            base = None  # one_tab stopped it

            # N tabs, each in its own browser context (its own renderer), changing at once
            pages = []
            for _ in range(args.tabs):
                c = browser.new_context(viewport=VIEWPORT)
                pages.append(open_tab(c, server.url))
            many: list[float] = []
            # Playwright's sync API is single-threaded: type the change into every tab,
            # one right after the other, so that all are in flight at once, then collect.
            for kp in kps:
                for pg in pages:
                    arm(pg, want[kp])
                for pg in pages:
                    type_kp(pg, kp)
                many += [latency(pg) for pg in pages]
            out["many_tabs_median_ms"] = statistics.median(many) * 1e3
            out["many_tabs_p95_ms"] = pct(many, 0.95) * 1e3
            browser.close()
    finally:
        server.stop()
        if base is not None:
            base.stop()
    if args.json:
        print(json.dumps(out))
    else:
        print(f"gain change -> metrics shown, {args.changes} changes, real Chromium:")
        print(f"  1 tab:  median {out['one_tab_median_ms']:6.1f} ms   p95 "
              f"{out['one_tab_p95_ms']:6.1f} ms   (targets 100 / 200 ms)")
        print(f"  {args.tabs} tabs: median {out['many_tabs_median_ms']:6.1f} ms   p95 "
              f"{out['many_tabs_p95_ms']:6.1f} ms   (all tabs changing at once)")
        if "baseline_one_tab_median_ms" in out:
            print(f"  1 tab on {args.baseline}: median {out['baseline_one_tab_median_ms']:6.1f}"
                  f" ms   p95 {out['baseline_one_tab_p95_ms']:6.1f} ms   (same run, "
                  "interleaved)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
