"""Write ``static/example-log.csv`` and ``static/example-log-slip.csv``: steps logged by
omnituner's OWN simulated plant.

Not a real robot: the pymunk plant of ``robopersia-2005`` with motor constants and a
camera latency that differ from the preset's (the "unknowns" ``omnituner identify``
should recover) and camera noise, on the preset's 50 Hz controller. The second log is
the same robot on a slippery floor (traction on, friction coefficient 0.4 where the
preset says 0.6): every wheel slips at the start. The values that made each log are
written into its comment lines.

    python scripts/make_example_log.py [--out static/example-log.csv]
                                       [--slip-out static/example-log-slip.csv]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sim import load_preset, simulate  # noqa: E402
from sim.identify import controller_of  # noqa: E402
from sim.robotlog import make_log, preset_header_line, to_csv  # noqa: E402

#: The plant the log was made with: what a fit should find (pymunk, seed 7).
HIDDEN = ("plant.model=pymunk", "motor.alpha=1.2", "motor.beta=11.5",
          "plant.camera_latency=2", "plant.camera_noise_pos=0.001",
          "plant.camera_noise_heading=0.01", "plant.seed=7")
#: ... and the floor of the slipping log.
SLIPPERY = ("plant.traction=on", "plant.friction_mu=0.4")


def write(out: str, hidden: tuple[str, ...]) -> None:
    config = load_preset("robopersia-2005", list(hidden))
    result = simulate(config)
    log = make_log(result.t, result.measured,
                   target=[config.step.target] * len(result.t))
    comments = [
        "SIMULATED, not a real robot: made by omnituner's own pymunk plant with",
        "  python scripts/make_example_log.py",
        "preset robopersia-2005 (gains, 50 Hz, step to x 0.5 m, y 0.3 m, theta 1 rad) with",
        "  " + " ".join(f"--set {h}" for h in hidden),
    ]
    if result.traction is not None:
        comments.append(f"  {result.slip_summary}")
    comments.append("columns: t [s], x [m], y [m], theta [rad]: the camera's poses the "
                    "controller saw; target_x, target_y, target_theta: its set point")
    # the controller the log was recorded with, for a closed-loop fit or replay
    comments.append(preset_header_line(controller_of(config))[2:])
    Path(out).write_text(to_csv(log, comments, decimals=6), encoding="utf-8")
    print(f"wrote {out} ({log.samples} rows)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "static" / "example-log.csv"))
    ap.add_argument("--slip-out", default=str(ROOT / "static" / "example-log-slip.csv"))
    args = ap.parse_args()
    write(args.out, HIDDEN)
    write(args.slip_out, HIDDEN + SLIPPERY)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
