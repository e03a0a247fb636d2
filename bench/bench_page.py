"""Benchmark of the page itself (issue 24, item 14): the dashboard against a bare viser
page (a grid and one slider), in the same run, in Debian's Chromium.

For each page, ``--rounds`` times, interleaved (bare, dashboard, bare, ...), each in a
fresh browser context:

* ready: from ``goto`` to the page's widgets (bare: the slider's box; dashboard: the
  metrics table and the status line, as the browser tests wait for them);
* idle CPU: the CPU seconds all Chromium processes spend per second of wall time over
  ``--idle`` seconds with the page left alone (from ``/proc/PID/stat``), starting
  ``--settle`` seconds after ready.

Then ``--changes`` typed values on each page (Position Kp on the dashboard, the slider's
box on the bare page): type the value, press Enter, and measure in the page's own clock
from the Enter keydown to

* the wire: the page handing the message that carries the value to viser's websocket
  worker (which sends it at once); the clock starts at Enter, or, where the page sends
  the value before Enter (the bare page sends every edit), at the box's input event;
* updated metrics (dashboard): the metrics cell showing the value this process computes
  for that Kp with ``sim`` (a stale or wrong update is never counted);

and count the websocket messages and bytes the page receives from the typing until
``--quiet`` seconds pass without one (the per-change stream). Also reported: how long
Playwright's ``fill`` + ``press`` took (they wait for the page's frames).

    python bench/bench_page.py [--rounds 3] [--changes 10] [--idle 8] [--json]
    python bench/bench_page.py --baseline /path/to/other/checkout   # its dashboard too

Every figure is a median. The machine's load average is printed: the ratio to the bare
page is the figure to compare between runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim import load_preset, simulate, with_gains  # noqa: E402
from tests.support.browser import (  # noqa: E402
    Lines,
    Server,
    chromium,
    chromium_path,
    free_port,
)

VIEWPORT = {"width": 1600, "height": 1000}
KEY = "x.overshoot_pct"
KP_LABEL = "Position Kp [V/m]"
BARE_LABEL = "Kp"

#: Installed before the page's own scripts: the Enter keydown's time, and every message
#: the page hands to viser's websocket worker to send (time and message), and the time
#: of the last batch the worker passed on from the server. (viser's websocket lives in
#: that worker, which sends a message as soon as it gets it.)
PROBE = """
(() => {
  window.__pb = {enter: null, input: null, sent: [], last: 0, metric: null, expect: null};
  window.addEventListener('input', () => { window.__pb.input = performance.now(); }, true);
  window.addEventListener('keydown', (e) => {
    if (e.key === 'Enter') window.__pb.enter = performance.now();
  }, true);
  const Real = window.Worker;
  window.Worker = class extends Real {
    constructor(...args) {
      super(...args);
      this.addEventListener('message', () => { window.__pb.last = performance.now(); });
    }
    postMessage(data, ...rest) {
      if (data && data.type === 'send') {
        let text = null;
        try { text = JSON.stringify(data.message); } catch (e) { text = null; }
        window.__pb.sent.push([performance.now(), text]);
      }
      return super.postMessage(data, ...rest);
    }
  };
  new MutationObserver(() => {
    const pb = window.__pb;
    if (pb.expect === null || pb.metric !== null) return;
    const cell = document.querySelector('[data-metric="__KEY__"]');
    if (cell && cell.getAttribute('data-value') === pb.expect) pb.metric = performance.now();
  }).observe(document, {subtree: true, childList: true, attributes: true,
                        characterData: true});
})();
""".replace("__KEY__", KEY)

BARE = """
import sys, threading, viser
server = viser.ViserServer(host="127.0.0.1", port=int(sys.argv[1]), verbose=False)
server.scene.set_up_direction("+z")
server.scene.add_grid("/field", width=4.0, height=4.0, plane="xy", cell_size=0.1,
                      section_size=0.5)
server.gui.add_slider("Kp", min=0.0, max=1000.0, step=0.5, initial_value=60.0)
print("bare page: http://127.0.0.1:" + sys.argv[1], flush=True)
threading.Event().wait()
"""


class Bare:
    """The bare viser page in a subprocess."""

    def __init__(self) -> None:
        self.port = free_port()
        self.proc = subprocess.Popen([sys.executable, "-c", BARE, str(self.port)],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True)
        if Lines(self.proc.stdout).wait_for(r"bare page: http", 60.0) is None:
            self.proc.kill()
            raise RuntimeError("the bare viser page did not start")
        self.url = f"http://127.0.0.1:{self.port}"

    def stop(self) -> None:
        self.proc.kill()
        self.proc.wait()


def chromium_cpu() -> float:
    """CPU seconds (user + system) of every Chromium process below this one."""
    tick = os.sysconf("SC_CLK_TCK")
    children: dict[int, list[tuple[int, str, list[str]]]] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        close = stat.rfind(")")
        comm = stat[stat.find("(") + 1:close]
        fields = stat[close + 2:].split()
        children.setdefault(int(fields[1]), []).append((int(d), comm, fields))
    total, todo = 0.0, [os.getpid()]
    while todo:
        for pid, comm, fields in children.get(todo.pop(), []):
            if "chrom" in comm.lower():
                total += (int(fields[11]) + int(fields[12])) / tick
            todo.append(pid)
    return total


def carries(text: str | None, value: float) -> bool:
    """Whether a sent message (as JSON) sets a widget to ``value``."""
    if not text:
        return False
    try:
        msg = json.loads(text)
    except ValueError:
        return False
    v = (msg.get("updates") or {}).get("value") if isinstance(msg, dict) else None
    return isinstance(v, (int, float)) and abs(v - value) < 1e-9


def box(page, label: str):
    return page.locator("label", has_text=label).first.locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]").locator(
        "input:not([type=hidden])").first


def open_page(browser, url: str, dashboard: bool):
    """A fresh context and page at ``url``, the seconds it took to be ready, and the
    list the websocket frames it receives go to (``(time.monotonic(), bytes)``)."""
    ctx = browser.new_context(viewport=VIEWPORT)
    ctx.add_init_script(PROBE)
    page = ctx.new_page()
    frames: list[tuple[float, int]] = []
    page.on("websocket", lambda ws: ws.on(
        "framereceived", lambda f: frames.append((time.monotonic(), len(f or b"")))))
    t0 = time.monotonic()
    page.goto(url)
    if dashboard:
        page.wait_for_selector(f'[data-metric="{KEY}"]', timeout=180_000)
        page.wait_for_selector("#ot-status", timeout=180_000)
    else:
        box(page, BARE_LABEL).wait_for(timeout=180_000)
    page.frames_received = frames  # type: ignore[attr-defined]
    return ctx, page, time.monotonic() - t0


def idle_cores(seconds: float) -> float:
    c0, t0 = chromium_cpu(), time.monotonic()
    time.sleep(seconds)
    return (chromium_cpu() - c0) / (time.monotonic() - t0)


def expected(kp: float) -> str:
    m = simulate(with_gains(load_preset("robopersia-2005"), "position", kp, 4.0)).metrics["x"]
    return repr(float(m.overshoot_pct))


def one_change(page, label: str, value: float, want: str | None, quiet: float,
               timeout: float = 60.0) -> dict[str, float | None]:
    page.evaluate("(w) => { const pb = window.__pb; pb.enter = null; pb.input = null; "
                  "pb.sent = []; pb.metric = null; pb.expect = w; }", want)
    frames = page.frames_received
    b = box(page, label)
    t0 = time.monotonic()
    n0 = len(frames)
    b.fill(f"{value:g}")
    b.press("Enter")
    typed = time.monotonic() - t0
    deadline = time.monotonic() + timeout
    wire = metric = None
    while time.monotonic() < deadline:
        pb = page.evaluate("() => ({enter: window.__pb.enter, input: window.__pb.input, "
                           "metric: window.__pb.metric, sent: window.__pb.sent, "
                           "last: window.__pb.last, now: performance.now()})")
        if wire is None and pb["enter"] is not None:
            wire = next(((t - (pb["enter"] if t >= pb["enter"] else pb["input"])) / 1e3
                         for t, text in pb["sent"] if carries(text, value)), None)
        if pb["metric"] is not None and pb["enter"] is not None:
            metric = (pb["metric"] - pb["enter"]) / 1e3
        done_metric = want is None or metric is not None
        if wire is not None and done_metric and pb["now"] - pb["last"] > quiet * 1e3:
            after = frames[n0:]
            return {"wire_s": wire, "metrics_s": metric, "typed_s": typed,
                    "messages": len(after), "kB": sum(n for _, n in after) / 1e3}
        time.sleep(0.05)
    raise RuntimeError(f"{label} = {value:g}: no update within {timeout:g} s "
                       f"(wire {wire}, metrics {metric})")


def med(rows: list[dict], key: str) -> float | None:
    vals = [r[key] for r in rows if r.get(key) is not None]
    return statistics.median(vals) if vals else None


def run(servers: dict, args, kps: list[float], want: dict[float, str]):
    """Ready times, idle CPU and changes of each page."""
    from playwright.sync_api import sync_playwright

    ready: dict[str, list[float]] = {k: [] for k in servers}
    idle: dict[str, list[float]] = {k: [] for k in servers}
    changes: dict[str, list[dict]] = {k: [] for k in servers}
    with sync_playwright() as p, chromium(p) as browser:
        for _ in range(args.rounds):
            for name, srv in servers.items():
                ctx, page, t = open_page(browser, srv.url, name != "bare")
                ready[name].append(t)
                time.sleep(args.settle)
                idle[name].append(idle_cores(args.idle))
                ctx.close()
        for name, srv in servers.items():
            ctx, page, _ = open_page(browser, srv.url, name != "bare")
            time.sleep(args.settle)
            label = BARE_LABEL if name == "bare" else KP_LABEL
            one_change(page, label, 40.5, None if name == "bare" else expected(40.5),
                       args.quiet)  # warm-up
            for kp in kps:
                changes[name].append(one_change(
                    page, label, kp, None if name == "bare" else want[kp], args.quiet))
            ctx.close()
    return ready, idle, changes


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--changes", type=int, default=10)
    ap.add_argument("--idle", type=float, default=8.0, help="seconds of idle measured")
    ap.add_argument("--settle", type=float, default=5.0,
                    help="seconds after ready before the idle measurement")
    ap.add_argument("--quiet", type=float, default=2.0,
                    help="a change's stream ends after this long without a message [s]")
    ap.add_argument("--baseline", default=None, metavar="TREE",
                    help="also measure the dashboard of the checkout at TREE")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if chromium_path() == "":
        print("no Chromium found (apt-get install chromium)", file=sys.stderr)
        return 2

    kps = [41.5 + 2.5 * i for i in range(args.changes)]
    want = {kp: expected(kp) for kp in kps}
    servers: dict[str, object] = {"bare": Bare(), "dashboard": Server()}
    if args.baseline:
        servers["baseline"] = Server(tree=args.baseline)
    try:
        ready, idle, changes = run(servers, args, kps, want)
    finally:
        for srv in servers.values():
            srv.stop()
    out: dict[str, object] = {"rounds": args.rounds, "changes": args.changes,
                              "load_avg_1min": os.getloadavg()[0], "cores": os.cpu_count()}
    for name in servers:
        out[name] = {"ready_s": statistics.median(ready[name]),
                     "idle_cores": statistics.median(idle[name]),
                     **{k: med(changes[name], k)
                        for k in ("wire_s", "metrics_s", "typed_s", "messages", "kB")},
                     "wire_max_s": max(r["wire_s"] for r in changes[name]),
                     "idle_all": idle[name]}
    for name in servers:
        if name != "bare":
            out[f"{name}_idle_vs_bare"] = out[name]["idle_cores"] / out["bare"]["idle_cores"]
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"medians: {args.rounds} page loads each, {args.changes} typed changes each; "
          f"{os.cpu_count()} cores, load average {out['load_avg_1min']:.1f}")
    print(f"  {'page':10} {'ready':>7} {'idle cores':>10} {'to wire':>8} {'to metrics':>10} "
          f"{'fill+Enter':>10} {'msgs':>5} {'kB':>6}")
    for name in servers:
        r = out[name]

        def f(v, unit="s", scale=1.0):
            return "-" if v is None else f"{v * scale:.0f} ms" if unit == "ms" else f"{v:.2f}"
        print(f"  {name:10} {r['ready_s']:6.1f}s {r['idle_cores']:10.2f} "
              f"{f(r['wire_s'], 'ms', 1e3):>8} {f(r['metrics_s'], 'ms', 1e3):>10} "
              f"{f(r['typed_s'], 'ms', 1e3):>10} {r['messages']:5.0f} {r['kB']:6.1f}")
    for name in servers:
        if name != "bare":
            print(f"  {name} idle CPU / bare page's: {out[f'{name}_idle_vs_bare']:.2f}x "
                  "(target <= 1.5x); targets: wire <= 150 ms, metrics <= 400 ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
