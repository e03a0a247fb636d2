"""Benchmark of stopping ``omnituner map`` (issue 26, item 13): from the signal to the
command's exit and to the last of its local workers gone, for Ctrl-C (SIGINT to the
process group, as a terminal sends it), SIGTERM and SIGKILL. Target: <= 2 s.

    python bench/bench_cli_stop.py [--repeats 3] [--json]
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from _timing import timing_parser  # noqa: E402

from tests.test_executor_lifetime import alive, start_map  # noqa: E402

LIMIT = 20.0  # [s] a worker alive this long after the signal is counted as this
SIGNALS = {"ctrl-c": signal.SIGINT, "sigterm": signal.SIGTERM, "sigkill": signal.SIGKILL}


def one(how: str) -> tuple[float, float]:
    proc, workers = start_map()
    time.sleep(1.0)  # the chunks are under way
    t0 = time.monotonic()
    if how == "ctrl-c":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(SIGNALS[how])
    proc.wait(120)
    exited = time.monotonic() - t0
    while any(alive(w) for w in workers) and time.monotonic() - t0 < LIMIT:
        time.sleep(0.01)
    gone = time.monotonic() - t0
    for w in workers:  # a worker that outlived the command (before the fix) is ended here
        if alive(w):
            os.kill(w, signal.SIGKILL)
    return exited, gone


def main() -> int:
    args = timing_parser(__doc__, repeats=3).parse_args()
    out: dict[str, float] = {}
    for how in SIGNALS:
        runs = [one(how) for _ in range(args.repeats)]
        out[f"{how}_exit_s"] = statistics.median(r[0] for r in runs)
        out[f"{how}_workers_gone_s"] = statistics.median(r[1] for r in runs)
    out["load_avg_1min"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps({**out, "repeats": args.repeats}))
        return 0
    print(f"omnituner map stopped, medians of {args.repeats}; load average "
          f"{out['load_avg_1min']:.1f} (target: workers gone <= 2 s)")
    for how in SIGNALS:
        print(f"  {how:8} command exits {out[f'{how}_exit_s']:6.2f} s   last worker gone "
              f"{out[f'{how}_workers_gone_s']:6.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
