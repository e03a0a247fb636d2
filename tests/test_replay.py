"""``omnituner replay`` and ``simulate --targets / --voltages-file`` (issue 19, item 1)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.cli import main
from sim import simulate
from sim.errors import LogError
from sim.replay import replay, run_sequence
from sim.robotlog import make_log, to_csv
from tests.helpers import cfg

ROBOT = ("motor.alpha=1.2", "motor.beta=11.5", "plant.camera_latency=1", "step.duration=2")


def test_an_open_loop_log_replays_onto_itself_and_pymunk_agrees():
    truth = cfg("plant.model=pymunk", *ROBOT)
    r = simulate(truth, [6.0, -4.0, 2.5])
    log = make_log(r.t, r.measured, r.u)
    same = replay(log, truth)
    assert same.mode == "open" and same.error["max_mm"] < 1e-6
    # the exact model driven by the same voltages: another integrator, the same robot
    other = replay(log, cfg("plant.model=exact", *ROBOT))
    assert other.plant == "exact" and 0 < other.error["rms_mm"] < 1.0
    assert len(other.windows) == 3 and other.windows[0][:2] == (0.0, pytest.approx(0.98))


def test_a_closed_loop_log_with_moving_set_points_replays_with_its_gains():
    c = cfg("plant.model=exact", *ROBOT)
    targets = np.zeros((101, 3))
    targets[:50] = (0.2, 0.0, 0.0)
    targets[50:] = (0.2, 0.3, 1.0)
    seq = run_sequence(c, 101, targets=targets)
    assert np.allclose(seq.pose[-1], (0.2, 0.3, 1.0), atol=0.02)
    log = make_log(seq.t, seq.measured, target=targets)
    assert replay(log, c).error["max_mm"] < 1e-9
    # other gains than the ones that ran: the replay misses the log
    wrong = replay(log, cfg("plant.model=exact", *ROBOT, "controller.position.kp=150"))
    assert wrong.error["max_mm"] > 5.0
    worst = wrong.worst(1)[0]
    assert worst[2] == max(w[2] for w in wrong.windows)
    with pytest.raises(LogError, match="--mode open needs the voltages"):
        replay(log, c, "open")


def test_replay_cli_json_keys_and_fit_file(tmp_path, capsys):
    truth = cfg("plant.model=exact", *ROBOT)
    r = simulate(truth)
    path = tmp_path / "log.csv"
    path.write_text(to_csv(make_log(r.t, r.measured)))
    fit = tmp_path / "fit.json"
    fit.write_text(json.dumps({"fitted": {"motor.alpha": {"value": 1.2},
                                          "motor.beta": {"value": 11.5},
                                          "plant.camera_latency": {"value": 1}}}))
    code = main(["replay", str(path), "--set", "plant.model=exact", "--set",
                 "step.duration=2", "--fit", str(fit), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0
    assert set(doc) >= {"t", "pose", "logged", "error", "windows"}
    assert set(doc["error"]) == {"rms_mm", "max_mm", "heading_rms_mrad"}
    assert set(doc["windows"][0]) == {"start", "end", "rms_mm"}
    assert doc["error"]["max_mm"] < 1e-6 and doc["plant"] == "exact"
    code = main(["replay", str(path), "--set", "plant.model=exact"])  # catalogue motor
    out = capsys.readouterr().out
    assert code == 0 and out.startswith("plant: exact; closed loop replay")
    assert "worst windows: " in out


def test_simulate_sequences_from_files(tmp_path, capsys):
    volts = tmp_path / "u.csv"
    volts.write_text("t,u1,u2,u3\n0,6,-4,2.5\n")
    c = ["--set", "plant.model=exact", "--set", "step.duration=1"]
    assert main(["simulate", *c, "--voltages-file", str(volts), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    held = simulate(cfg("plant.model=exact", "step.duration=1"), [6.0, -4.0, 2.5])
    np.testing.assert_allclose(doc["pose"], held.pose, atol=1e-12)
    assert doc["plant"] == "exact"
    targets = tmp_path / "t.csv"
    targets.write_text("t,x,y,theta\n0,0.2,0,0\n1,0.2,0.2,0.5\n")
    assert main(["simulate", *c[:2], "--set", "step.duration=3", "--targets",
                 str(targets), "--json"]) == 0
    pose = np.array(json.loads(capsys.readouterr().out)["pose"])
    assert abs(pose[45, 1]) < 0.01 and pose[-1] == pytest.approx([0.2, 0.2, 0.5], abs=0.02)
    targets.write_text("t,x,y\n0,1,2\n")
    assert main(["simulate", "--targets", str(targets)]) == 2
    err = capsys.readouterr().err
    assert "row 2 has 3 values" in err and len(err.strip().splitlines()) == 1
