"""What the timing benches share: their arguments, interleaved repeats and medians
(every case sees the same machine noise), and the ``--json`` line."""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable


def timing_parser(doc: str, repeats: int = 7) -> argparse.ArgumentParser:
    """``--repeats`` (default ``repeats``) and ``--json``, described by ``doc``'s first
    line: a bench adds its own arguments, then parses."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=repeats)
    ap.add_argument("--json", action="store_true")
    return ap


def json_line(medians: dict[str, float], repeats: int, **extra: object) -> str:
    """The ``--json`` line: each median as ``<name>_s`` [s], then ``extra``, then
    ``repeats``."""
    return json.dumps({**{f"{k}_s": v for k, v in medians.items()}, **extra,
                       "repeats": repeats})


def interleaved_medians(jobs: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median seconds of each job, run round-robin ``repeats`` times after one warm-up."""
    for job in jobs.values():
        job()
    times: dict[str, list[float]] = {k: [] for k in jobs}
    for _ in range(repeats):
        for name, job in jobs.items():
            t0 = time.perf_counter()
            job()
            times[name].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}
