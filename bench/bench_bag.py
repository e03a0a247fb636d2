"""Benchmark of reading and resampling a large bag (issue 20, "Real logs in").

Writes (in a temporary folder, never committed) two MCAP rosbag2 bags of a robot
recorded as a motion-capture system does: ``/robot/pose`` (PoseStamped) at 200 Hz and a
camera topic (``sensor_msgs/msg/Image``, 64 kB frames at 10 Hz) that the reader must
skip; one of about 25 MB and one of about 100 MB (4x as long). For each:
:func:`sim.robotlog.load_log` onto the 50 Hz control grid, its time (median of
interleaved repeats) and its peak memory (``tracemalloc``: every Python and numpy
allocation, the bag's bytes included if they were held). Baseline in the same run:
rosbags' own iteration over the pose messages without decoding them. The reader
streams message by message: its memory is what the poses it keeps take (4 numbers a
message), not the bag's size.

    python bench/bench_bag.py [--repeats 3] [--json]
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _timing import interleaved_medians, timing_parser  # noqa: E402

from sim.robotlog import LogOptions, load_log  # noqa: E402

POSE_HZ, IMAGE_HZ, IMAGE_BYTES = 200, 10, 64_000


def write(path: Path, seconds: float) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    frame = np.random.default_rng(0).integers(0, 255, IMAGE_BYTES, dtype=np.uint8)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        pc = w.add_connection("/robot/pose", "geometry_msgs/msg/PoseStamped", typestore=store)
        ic = w.add_connection("/camera/image", "sensor_msgs/msg/Image", typestore=store)
        n = int(seconds * POSE_HZ)
        for k in range(n):
            ns = 1_700_000_000_000_000_000 + k * 1_000_000_000 // POSE_HZ
            t = k / POSE_HZ
            th = 0.5 * math.sin(t)
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            hdr = T["std_msgs/msg/Header"](stamp=stamp, frame_id="world")
            msg = T["geometry_msgs/msg/PoseStamped"](header=hdr, pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=math.cos(t), y=math.sin(t), z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(th / 2),
                                                              w=math.cos(th / 2))))
            w.write(pc, ns, store.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))
            if k % (POSE_HZ // IMAGE_HZ) == 0:
                img = T["sensor_msgs/msg/Image"](header=hdr, height=200, width=320,
                                                 encoding="mono8", is_bigendian=0, step=320,
                                                 data=frame)
                w.write(ic, ns, store.serialize_cdr(img, "sensor_msgs/msg/Image"))
    return path


def bag_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.iterdir())


def raw_iteration(path: Path) -> int:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as r:
        conns = [c for c in r.connections if c.topic == "/robot/pose"]
        return sum(1 for _ in r.messages(connections=conns))


def peak_memory(job) -> float:
    tracemalloc.start()
    job()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 1e6


def main() -> int:
    ap = timing_parser(__doc__, repeats=3)
    args = ap.parse_args()
    out = {}
    with tempfile.TemporaryDirectory(prefix="omnituner-bench-bag-") as tmp:
        bags = {}
        for name, seconds in (("25MB", 37.5), ("100MB", 150.0)):
            t0 = time.perf_counter()
            bags[name] = write(Path(tmp) / name, seconds)
            print(f"wrote {name}: {bag_bytes(bags[name]) / 1e6:.1f} MB, {seconds:g} s "
                  f"({time.perf_counter() - t0:.1f} s to write)", file=sys.stderr)
        opts = LogOptions(topic="/robot/pose")
        jobs = {}
        for name, path in bags.items():
            jobs[f"load_{name}"] = lambda p=path: load_log(p, 50.0, opts)
            jobs[f"raw_{name}"] = lambda p=path: raw_iteration(p)
        med = interleaved_medians(jobs, args.repeats)
        for name, path in bags.items():
            log = load_log(path, 50.0, opts)
            out[name] = {"bag_mb": round(bag_bytes(path) / 1e6, 1),
                         "pose_messages": log.messages, "samples": log.samples,
                         "load_s": round(med[f"load_{name}"], 3),
                         "raw_iteration_s": round(med[f"raw_{name}"], 3),
                         "load_peak_mb": round(peak_memory(
                             lambda p=path: load_log(p, 50.0, opts)), 1)}
    if args.json:
        print(json.dumps({**out, "repeats": args.repeats}))
    else:
        for name, r in out.items():
            print(f"{name}: {r['bag_mb']} MB, {r['pose_messages']} poses -> {r['samples']} "
                  f"samples; load_log {r['load_s']} s (raw iteration {r['raw_iteration_s']} s), "
                  f"peak memory {r['load_peak_mb']} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
