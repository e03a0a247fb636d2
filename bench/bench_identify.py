"""Benchmark of ``omnituner identify`` (issue: fit the model to the user's robot, "Speed").

Fits alpha, beta and the camera latency to the shipped 3 s log at 50 Hz
(``static/example-log.csv``, made by the project's own pymunk plant), starting from
the ``robopersia-2005`` preset. Baseline in the same run: one plain closed-loop
``simulate`` of the same 3 s on ``exact``; also one batch replay (the fit's unit of
work: the parameter set and its 4 central perturbations). Then the slipping log
(``static/example-log-slip.csv``, the same robot on a floor with friction 0.4) fitted
on the traction plant for alpha, beta, the friction coefficient and the latency,
against one closed-loop ``simulate`` of 3 s on ``exact`` with traction on. And issue
19's case: a 12 s, 3-wheel closed-loop log of the pymunk plant on a floor that slips
(friction 0.4), 1 frame of latency and camera noise, fitted with the default command
(alpha, beta, latency, a quarter held out), against one 3 s ``simulate`` (the CLI's
default plant, pymunk). Medians over interleaved repeats.

    python bench/bench_identify.py [--repeats 7] [--json]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _timing import interleaved_medians, json_line, timing_parser  # noqa: E402

from sim import load_preset, simulate  # noqa: E402
from sim.identify import controller_voltages, identify, log_config  # noqa: E402
from sim.robotlog import make_log, read_log  # noqa: E402
from sim.simulate import replay_batch  # noqa: E402

TARGET_S = 3.0  # [s] the bound for this fit


def main() -> int:
    args = timing_parser(__doc__).parse_args()
    config = load_preset("robopersia-2005")
    log = read_log(ROOT / "static" / "example-log.csv", config.controller.rate_hz)
    exact = load_preset("robopersia-2005", ["plant.model=exact", "step.duration=3"])
    base = log_config(config, log)
    u = controller_voltages(log, base)
    slip_config = load_preset("robopersia-2005", ["plant.traction=on"])
    slip_log = read_log(ROOT / "static" / "example-log-slip.csv", config.controller.rate_hz)
    slip_fit = "motor.alpha,motor.beta,plant.friction_mu,plant.camera_latency"
    exact_slip = load_preset("robopersia-2005", ["plant.model=exact", "step.duration=3",
                                                 "plant.traction=on"])
    params = {"motor.alpha": 1.4543 * np.exp([0, 1e-5, -1e-5, 0, 0]),
              "motor.beta": 9.094 * np.exp([0, 0, 0, 1e-5, -1e-5])}
    long_truth = load_preset("robopersia-2005", [
        "plant.model=pymunk", "plant.traction=on", "plant.friction_mu=0.4",
        "motor.alpha=1.2", "motor.beta=11.5", "plant.camera_latency=1",
        "plant.camera_noise_pos=0.0005", "plant.camera_noise_heading=0.005",
        "step.duration=12"])
    run12 = simulate(long_truth)
    log12 = make_log(run12.t, run12.measured, source="slip12.csv")
    pymunk3 = load_preset("robopersia-2005", ["plant.model=pymunk", "step.duration=3"])
    jobs = {
        "identify_12s": lambda: identify(log12, config),
        "simulate_3s_pymunk": lambda: simulate(pymunk3),
        "identify": lambda: identify(log, config),
        "simulate": lambda: simulate(exact),
        "replay_batch": lambda: replay_batch(base, u, params),
        "identify_slip": lambda: identify(slip_log, slip_config, slip_fit),
        "simulate_traction": lambda: simulate(exact_slip),
    }
    med = interleaved_medians(jobs, args.repeats)
    res = identify(log, config)
    slip = identify(slip_log, slip_config, slip_fit)
    ratio = med["identify"] / med["simulate"]
    ratio_slip = med["identify_slip"] / med["simulate_traction"]
    ratio12 = med["identify_12s"] / med["simulate_3s_pymunk"]
    if args.json:
        print(json_line(med, args.repeats, ratio_to_simulate=ratio,
                        batch_simulations=res.simulations, samples=log.samples,
                        slip_ratio_to_simulate=ratio_slip,
                        slip_batch_simulations=slip.simulations,
                        long_ratio_to_simulate=ratio12))
        return 0
    print(f"median of {args.repeats}, {log.samples} samples, fit alpha, beta, latency:")
    print(f"  identify                        {med['identify']:7.3f} s  "
          f"({res.simulations} batch replays, {ratio:.0f}x one simulate)   "
          f"target <= {TARGET_S:g} s")
    print(f"  baseline: one simulate (exact)  {med['simulate'] * 1000:7.2f} ms")
    print(f"  one batch replay (5 members)    {med['replay_batch'] * 1000:7.2f} ms")
    print("slipping log, traction plant, fit alpha, beta, friction, latency:")
    print(f"  identify                        {med['identify_slip']:7.3f} s  "
          f"({slip.simulations} batch replays of 9 members, {ratio_slip:.0f}x one simulate)")
    print(f"  baseline: one simulate (exact, traction) "
          f"{med['simulate_traction'] * 1000:7.2f} ms")
    print("12 s slipping pymunk log, default fit (alpha, beta, latency, hold-out 0.25):")
    print(f"  identify                        {med['identify_12s']:7.3f} s  "
          f"({ratio12:.1f}x one 3 s simulate)   target <= 10 s")
    print(f"  baseline: one simulate (pymunk, 3 s) {med['simulate_3s_pymunk']:7.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
