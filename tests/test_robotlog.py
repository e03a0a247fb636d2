"""Robot logs: CSV and ROS 2 bags (written here with ``rosbags``) read alike."""

from __future__ import annotations

import math
import shutil
import zipfile

import numpy as np
import pytest

from sim import simulate
from sim.errors import LogError
from sim.identify import identify
from sim.robotlog import (
    LogOptions,
    bag_topics,
    load_log,
    make_log,
    parse_csv,
    read_log,
    to_csv,
)
from tests.bags import write_bag
from tests.helpers import cfg, step_log

RATE = 50.0
NOISE = ("plant.camera_noise_pos=0.001", "plant.camera_noise_heading=0.01")
T0_NS = 1_700_000_000_123_456_789  # a bag's clock: wall time in ns


@pytest.fixture(scope="module")
def closed_loop_run():
    r = simulate(cfg("plant.model=exact", "motor.alpha=1.3", "motor.beta=10.5",
                     "plant.camera_latency=1", *NOISE, "plant.seed=11", "step.duration=2"))
    return r


@pytest.fixture(scope="module")
def open_loop_run():
    return simulate(cfg("plant.model=exact", "motor.alpha=1.3", "motor.beta=10.5", *NOISE,
                        "step.duration=1.5"), [5.0, -2.0, 1.0])


def stamps(n: int) -> list[int]:
    return [T0_NS + round(k * 1e9 / RATE) for k in range(n)]


def test_csv_round_trip_with_comments_voltages_and_targets():
    t = np.arange(4) * 0.02
    pose = np.array([[0, 0, 0], [0.01, 0.002, 0.1], [0.02, 0.003, 0.2], [0.03, 0.0, 3.1]])
    u = np.array([[1, 2, 3], [1.5, 2.5, 3.5], [0, 0, 0], [-1, -2, -3.0]])
    tgt = np.tile([0.5, 0.3, 1.0], (4, 1))
    log = make_log(t, pose, u, tgt, source="a.csv")
    back = parse_csv(to_csv(log, ["made here", "second line"]), "a.csv")
    np.testing.assert_array_equal(back.pose, pose)
    np.testing.assert_array_equal(back.voltages, u)
    np.testing.assert_array_equal(back.target, tgt)
    # extra columns are ignored; column order is free
    text = "theta,x,speed,t,y\n0,0,9,0,0\n0.1,0.01,9,0.02,0.002\n"
    back = parse_csv(text)
    np.testing.assert_array_equal(back.pose, [[0, 0, 0], [0.01, 0.002, 0.1]])
    assert back.voltages is None and back.target is None


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_gives_the_same_fit_as_the_csv(tmp_path, storage, closed_loop_run):
    r = closed_loop_run
    csv_path = tmp_path / "log.csv"
    csv_path.write_text(to_csv(step_log(r)))
    bag = write_bag(tmp_path / f"bag_{storage}", storage, stamps(len(r.t)), r.measured)
    from_csv = read_log(csv_path, RATE)
    from_bag = load_log(bag, RATE, LogOptions(topic="/robot/pose",
                                              step_target=r.config.step.target))
    np.testing.assert_allclose(from_bag.pose, from_csv.pose, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(from_bag.target, from_csv.target)
    assert from_bag.messages == len(r.t) and f"{len(r.t)} messages on /robot/pose" in \
        from_bag.note
    a, b = identify(from_csv, cfg()), identify(from_bag, cfg())
    for key, e in a.fitted.items():
        assert b.fitted[key].value == pytest.approx(e.value, rel=1e-9)
        assert b.fitted[key].std == pytest.approx(e.std, rel=1e-6, abs=1e-12)
    assert a.fitted["motor.alpha"].value == pytest.approx(1.3, rel=0.03)
    assert a.fitted["plant.camera_latency"].value == 1


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_open_loop_bag_with_voltage_topic_equals_the_csv(tmp_path, storage, open_loop_run):
    r = open_loop_run
    csv_log = parse_csv(to_csv(make_log(r.t, r.measured, r.u)))
    bag = write_bag(tmp_path / "bag", storage, stamps(len(r.t)), r.measured, r.u)
    log = read_log(bag, RATE, "/robot/pose", "/robot/wheel_voltages")
    np.testing.assert_array_equal(log.voltages, csv_log.voltages)
    np.testing.assert_allclose(log.pose, csv_log.pose, rtol=0, atol=1e-12)
    a, b = identify(csv_log, cfg()), identify(log, cfg())
    assert b.open_loop
    for key, e in a.fitted.items():
        assert b.fitted[key].value == pytest.approx(e.value, rel=1e-9)


@pytest.mark.parametrize("msgtype", ["geometry_msgs/msg/Pose2D", "nav_msgs/msg/Odometry"])
def test_pose2d_and_odometry_headings(tmp_path, msgtype):
    theta = np.linspace(-3.0, 3.0, 20)  # crosses no wrap; quaternion yaw in (-pi, pi]
    pose = np.column_stack([np.linspace(0, 0.1, 20), np.linspace(0, -0.05, 20), theta])
    bag = write_bag(tmp_path / "bag", "mcap", stamps(20), pose, pose_type=msgtype)
    log = read_log(bag, RATE)  # the only pose topic is found without --topic
    np.testing.assert_allclose(log.pose, pose, atol=1e-12)


def test_faster_topic_is_resampled_onto_the_control_periods(tmp_path):
    """A 100 Hz pose topic with jittered stamps: linear interpolation at k T."""
    rng = np.random.default_rng(0)
    n = 41  # 0.4 s at 100 Hz
    t = np.arange(n) * 0.01 + np.concatenate([[0.0], rng.uniform(-0.002, 0.002, n - 1)])
    heading = 2.5 + 2.0 * t  # crosses +pi: the reader unwraps before interpolating
    pose = np.column_stack([0.3 * t, t**2, np.arctan2(np.sin(heading), np.cos(heading))])
    ns = [T0_NS + round(v * 1e9) for v in t]
    log = read_log(write_bag(tmp_path / "bag", "sqlite3", ns, pose), RATE, "/robot/pose")
    tk = np.arange(log.samples) / RATE
    assert log.samples == math.floor(t[-1] * RATE + 1e-9) + 1
    np.testing.assert_allclose(log.pose[:, 0], 0.3 * tk, atol=1e-12)
    np.testing.assert_allclose(log.pose[:, 1], np.interp(tk, t, t**2), atol=1e-12)
    np.testing.assert_allclose(log.pose[:, 2], np.interp(tk, t, heading), atol=1e-9)
    assert f"messages on /robot/pose resampled onto {log.samples} control samples" in log.note


def test_zipped_bag_folder_and_bare_mcap_file(tmp_path, closed_loop_run):
    r = closed_loop_run
    bag = write_bag(tmp_path / "run7", "mcap", stamps(len(r.t)), r.measured)
    direct = read_log(bag, RATE, "/robot/pose")
    archive = tmp_path / "run7.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for f in bag.iterdir():
            zf.write(f, f"run7/{f.name}")
    np.testing.assert_array_equal(read_log(archive, RATE, "/robot/pose").pose, direct.pose)
    (mcap,) = bag.glob("*.mcap")
    np.testing.assert_array_equal(read_log(mcap, RATE, "/robot/pose").pose, direct.pose)
    topics = {t.name: (t.msgtype, t.count) for t in bag_topics(archive)}
    assert topics["/robot/pose"] == ("geometry_msgs/msg/PoseStamped", len(r.t))
    assert topics["/status"] == ("std_msgs/msg/String", 1)


def test_a_zip_member_cannot_escape(tmp_path):
    archive = tmp_path / "evil.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("../outside.txt", "x")
    with pytest.raises(LogError, match="outside"):
        read_log(archive, RATE)
    assert not (tmp_path.parent / "outside.txt").exists()


@pytest.mark.parametrize(("text", "match"), [
    ("", "empty"),
    ("t,x,y\n0,0,0\n", "missing column 'theta'"),
    ("t,x,y,theta\n", "no data rows"),
    ("t,x,y,theta\n0,0,0,0\n0.02,abc,0,0\n", "line 3, column x: 'abc' is not a number"),
    ("# a comment\nt,x,y,theta\n0,0,0,0\n\n0.02,nan,0,0\n",
     "line 5, column x: 'nan' is not a finite"),
    ("t,x,y,theta\n0,0,0,0\n0.04,0,0,0\n0.02,0,0,0\n", "line 4: time does not increase"),
    ("t,x,y,theta\n0,0,0,0\n0.02,0,0\n", "line 3 has 3 fields"),
    ("t,x,y,theta,u1,u3\n0,0,0,0,1,1\n", "without gaps"),
    ("t,x,y,theta,target_x\n0,0,0,0,1\n", "needs all of target_x"),
    ("t,x,x,y,theta\n0,0,0,0,0\n", "appears twice"),
])
def test_bad_csv_is_named(text, match):
    with pytest.raises(LogError, match=match):
        parse_csv(text, "bad.csv")


def test_rows_at_another_rate_are_resampled(tmp_path):
    """A 30 Hz CSV goes onto the 50 Hz grid like a bag: x = 0.3 t interpolates exactly."""
    p = tmp_path / "slow.csv"
    p.write_text("t,x,y,theta\n" + "".join(f"{k / 30},{0.3 * k / 30},0,0\n" for k in range(31)))
    log = read_log(p, RATE)
    assert log.samples == 51 and "31 rows resampled onto 51 control samples" in log.note
    np.testing.assert_allclose(log.pose[:, 0], 0.3 * np.arange(51) / RATE, atol=1e-12)
    assert log.spacing == pytest.approx((1 / 30, 1 / 30), rel=1e-6)


def test_bad_bags_are_named(tmp_path, closed_loop_run):
    r = closed_loop_run
    bag = write_bag(tmp_path / "bag", "mcap", stamps(len(r.t)), r.measured)
    with pytest.raises(LogError, match=r"no topic '/camera' in the bag; topics: /robot/pose"):
        read_log(bag, RATE, "/camera")
    with pytest.raises(LogError, match="topic /status is std_msgs/msg/String"):
        read_log(bag, RATE, "/status")
    with pytest.raises(LogError, match="no topic '/volts'"):
        read_log(bag, RATE, "/robot/pose", "/volts")
    broken = tmp_path / "broken"
    shutil.copytree(bag, broken)
    (broken / "metadata.yaml").write_text("not: [valid")
    with pytest.raises(LogError, match="cannot read the bag"):
        read_log(broken, RATE)
    fake = tmp_path / "fake.zip"
    fake.write_text("not a zip")
    with pytest.raises(LogError, match="not a zip"):
        read_log(fake, RATE)
    with pytest.raises(LogError, match="no such file"):
        read_log(tmp_path / "none.csv", RATE)
