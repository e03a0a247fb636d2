"""Logs as robots record them: ROS 1 bags, rosbag2 without type definitions, MCAP with
/tf and PoseWithCovarianceStamped, a jittered CSV with its own headers, dropouts, a
long log; each gives the fit of the clean CSV of the same motion, within its interval.
A pose-only log is refused; ``inspect`` describes one truthfully."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from app.cli import main
from sim import simulate
from sim.errors import LogError
from sim.identify import identify
from sim.loginspect import inspect_log
from sim.robotlog import LogOptions, load_log, make_log, to_csv
from sim.simulate import replay_batch
from tests.bags import strip_definitions, write_bag, write_ros1_bag, write_tf_bag
from tests.helpers import cfg, step_log

RATE, T = 50.0, 0.02
T0 = 1_700_000_000_000_000_000  # [ns]
TRUTH = ("plant.model=exact", "motor.alpha=1.3", "motor.beta=10.5", "plant.camera_latency=1",
         "plant.camera_noise_pos=0.001", "plant.camera_noise_heading=0.01", "plant.seed=5")
FIT = "motor.alpha,motor.beta"


@pytest.fixture(scope="module")
def run():
    return simulate(cfg(*TRUTH, "step.duration=2"))


@pytest.fixture(scope="module")
def clean(run):
    return identify(step_log(run), cfg("plant.camera_latency=1"), FIT)


def agrees(res, ref):
    """The clean log's fit lies inside this log's 95 % interval, and the two differ by
    less than 1.96 standard deviations of their difference."""
    for k, e in ref.fitted.items():
        got = res.fitted[k]
        lo, hi = got.ci95
        assert lo <= e.value <= hi, (k, e.value, got.ci95)
        assert abs(got.value - e.value) < 1.96 * math.hypot(got.std, e.std), (k, got, e)


def ns(n):
    return [T0 + round(k * 1e9 / RATE) for k in range(n)]


def target_of(run):
    return tuple(run.config.step.target)


def test_ros1_bag_header_stamps_and_receive_times(tmp_path, run, clean):
    bag = write_ros1_bag(tmp_path / "robot.bag", ns(len(run.t)), run.measured)
    log = load_log(bag, RATE, LogOptions(step_target=target_of(run)))
    np.testing.assert_allclose(log.pose, run.measured, atol=1e-12)
    agrees(identify(log, cfg("plant.camera_latency=1"), FIT), clean)
    received = load_log(bag, RATE, LogOptions(time="receive"))  # 3 ms later, same spacing
    np.testing.assert_allclose(received.pose, run.measured, atol=1e-12)
    assert [t.name for t in log.topics] == ["/robot/pose"]


def test_ros1_float32_commands_replay_open_loop(tmp_path):
    r = simulate(cfg(*TRUTH, "step.duration=1"), [4.0, -2.0, 1.0])
    bag = write_ros1_bag(tmp_path / "cmd.bag", ns(len(r.t)), r.measured, r.u)
    log = load_log(bag, RATE, LogOptions(voltage_topic="/wheel_cmd"))
    np.testing.assert_allclose(log.voltages, r.u, atol=1e-6)  # float32 on the wire
    half = load_log(bag, RATE, LogOptions(voltage_topic="/wheel_cmd", command_scale=0.5))
    np.testing.assert_allclose(half.voltages, 0.5 * np.asarray(r.u), atol=1e-6)


def test_rosbag2_without_type_definitions_uses_the_default_typestore(tmp_path, run, clean):
    bag = strip_definitions(write_bag(tmp_path / "humble", "sqlite3", ns(len(run.t)),
                                      run.measured))
    log = load_log(bag, RATE, LogOptions(topic="/robot/pose", step_target=target_of(run)))
    assert "no type definitions in the bag: read with the ros2_humble typestore" in log.note
    agrees(identify(log, cfg("plant.camera_latency=1"), FIT), clean)


def test_mcap_tf_and_amcl_pose(tmp_path, run, clean):
    bag = write_tf_bag(tmp_path / "tb3", ns(len(run.t)), run.measured)
    with pytest.raises(LogError, match=r"several transforms \(odom->base_link, odom->camera\)"):
        load_log(bag, RATE, LogOptions(topic="/tf"))
    tf = load_log(bag, RATE, LogOptions(topic="/tf", frame="base_link", parent="odom",
                                        step_target=target_of(run)))
    amcl = load_log(bag, RATE, LogOptions(topic="/amcl_pose", step_target=target_of(run)))
    np.testing.assert_allclose(tf.pose, run.measured, atol=1e-12)
    np.testing.assert_allclose(amcl.pose, run.measured, atol=1e-12)
    assert not tf.warnings
    agrees(identify(tf, cfg("plant.camera_latency=1"), FIT), clean)
    tilted = write_tf_bag(tmp_path / "tilted", ns(len(run.t)), run.measured, tilt=0.1)
    log = load_log(tilted, RATE, LogOptions(topic="/tf", frame="base_link"))
    assert any("5.7 degrees" in w and "not planar" in w for w in log.warnings)
    np.testing.assert_allclose(log.pose, run.measured, atol=1e-12)  # the yaw is kept


def test_jittered_csv_with_its_own_headers_in_degrees(tmp_path, run, clean):
    rng = np.random.default_rng(1)
    n = len(run.t)
    t = np.arange(n) * T + np.concatenate([[0], rng.uniform(-0.125, 0.125, n - 2) * T, [0]])
    pose = np.column_stack([np.interp(t, run.t, run.measured[:, j]) for j in range(3)])
    lines = ["time,pos_x,pos_y,yaw_deg,goal_x,goal_y,goal_yaw"]
    tx, ty, tt = target_of(run)
    for k in range(n):
        lines.append(f"{float(t[k])!r},{float(pose[k, 0])!r},{float(pose[k, 1])!r},"
                     f"{math.degrees(pose[k, 2])!r},"
                     f"{tx},{ty},{math.degrees(tt)!r}")
    p = tmp_path / "ssl.csv"
    p.write_text("\n".join(lines) + "\n")
    cols = ("t=time,x=pos_x,y=pos_y,theta=yaw_deg,target_x=goal_x,target_y=goal_y,"
            "target_theta=goal_yaw")
    code = main(["identify", str(p), "--columns", cols, "--angle-unit", "deg", "--fit", FIT,
                 "--set", "plant.camera_latency=1", "--json"])
    assert code == 0
    from sim.robotlog import parse_columns

    log = load_log(p, RATE, LogOptions(columns=parse_columns(cols), angle_unit="deg"))
    med, worst = log.spacing
    assert med == pytest.approx(T, rel=0.05) and 1.2 * T < worst <= 1.25 * T + 1e-9
    np.testing.assert_allclose(log.target[-1], target_of(run), atol=1e-12)
    agrees(identify(log, cfg("plant.camera_latency=1"), FIT), clean)


def test_dropouts_split_the_log_into_segments_fitted_together(tmp_path, run, clean):
    keep = np.ones(len(run.t), dtype=bool)
    keep[(run.t > 0.5) & (run.t < 0.7)] = False  # 0.2 s without a pose, twice
    keep[(run.t > 1.1) & (run.t < 1.3)] = False  # leaves 0.7-1.1 s: too short, dropped
    keep[(run.t > 1.9) & (run.t < 1.97)] = False  # leaves a 2-sample tail: dropped
    bag = write_bag(tmp_path / "mocap", "mcap", [s for s, k in zip(ns(len(run.t)), keep,
                                                                    strict=True) if k],
                    run.measured[keep], extra_topic=False)
    log = load_log(bag, RATE, LogOptions(step_target=target_of(run)))
    assert len(log.gaps) == 3 and log.gaps[0][1] == pytest.approx(0.2, abs=1e-9)
    assert len(log.parts()) == 4
    res = identify(log, cfg("plant.camera_latency=1"), FIT)
    np.testing.assert_allclose(res.segments, [(0.0, 0.5), (1.3, 1.88)], atol=1e-9)
    assert sum("dropped" in w for w in res.warnings) == 2
    assert any("0.7-1.1 s dropped" in w for w in res.warnings)
    assert any("2 segments fitted together" in n for n in res.notes)
    agrees(res, clean)


def test_a_long_log_is_fitted_on_its_most_excited_windows():
    """90 s of open-loop voltages that change every 1.5 s, with the robot resting (0 V)
    for most of it: the fit takes the moving windows up to its budget."""
    config = cfg(*TRUTH)
    rng = np.random.default_rng(4)
    n = int(90 / T) + 1
    u = np.zeros((n, 3))
    busy = (np.arange(n) * T // 15) % 3 == 1  # 15 s of moves, 30 s of rest
    levels = rng.uniform(-3, 3, (n // 75 + 1, 3))
    u[busy] = levels[np.arange(n)[busy] // 75]
    pose = replay_batch(config, u).pose[0]
    z = pose + rng.normal(0, [1e-3, 1e-3, 1e-2], pose.shape)
    log = make_log(np.arange(n) * T, z, u, source="long.csv")
    ref = identify(make_log(np.arange(301) * T, z[750:1051] - 0, u[750:1051], source="clean"),
                   cfg(), "motor.alpha,motor.beta")
    res = identify(log, cfg(), "motor.alpha,motor.beta", budget_s=6.0)
    (note,) = [m for m in res.notes if "most excitation" in m]
    assert "more than the fit's 6 s" in note
    for a, b in res.segments:  # every window lies in a stretch of moves
        assert busy[int(round(a / T)):int(round(b / T))].mean() > 0.9
    agrees(res, ref)


def _pose_only(rng):
    """4 s of smooth voltages (sinusoids under a sin² envelope, so they start and end
    at 0 V), camera noise 1 mm / 0.01 rad, two 0.2 s dropouts: the true body-frame
    accelerations and the log of poses only."""
    config = cfg(*TRUTH)
    n = int(4 / T) + 1
    tk = np.arange(n) * T
    env = np.sin(np.pi * tk / 4.0) ** 2
    u = np.column_stack([4 * env * np.sin(2 * np.pi * 0.5 * tk + p) for p in (0, 2, 4)])
    pose = replay_batch(config, u).pose[0]
    v = np.gradient(pose, T, axis=0)
    a = np.gradient(v, T, axis=0)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    acc = np.column_stack([c * a[:, 0] + s * a[:, 1], -s * a[:, 0] + c * a[:, 1], a[:, 2]])
    z = pose + rng.normal(0, [1e-3, 1e-3, 1e-2], pose.shape)
    keep = ~(((tk > 0.6) & (tk < 0.8)) | ((tk > 3.3) & (tk < 3.5)))
    return acc[1:-1], tk[keep], z[keep]


def test_a_pose_only_log_is_refused_and_inspected_truthfully(tmp_path, capsys):
    acc, t, z = _pose_only(np.random.default_rng(2))
    p = tmp_path / "teleop.csv"
    p.write_text(to_csv(make_log(t, z)))
    assert main(["identify", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "poses only, no commands and no set points" in err
    assert "--voltage-topic" in err and "target_x" in err and "--step-target" in err
    assert main(["inspect", str(p), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert set(info) >= {"topics", "duration_s", "rate_hz", "spacing_s", "gaps", "stamps",
                         "noise", "peak_speed", "peak_accel", "excitation", "supports"}
    assert info["rate_hz"] == pytest.approx(RATE, rel=0.1)
    assert [g["t"] for g in info["gaps"]] == pytest.approx([0.6, 3.3], rel=0.1)
    assert [g["length_s"] for g in info["gaps"]] == pytest.approx([0.2, 0.2], rel=0.1)
    assert info["noise"]["pos_m"] == pytest.approx(1e-3, rel=0.1)
    assert info["noise"]["heading_rad"] == pytest.approx(1e-2, rel=0.1)
    for j, ax in enumerate(("x", "y")):
        assert info["peak_accel"][ax] == pytest.approx(np.abs(acc[:, j]).max(), rel=0.1)
    assert "no commands" in info["supports"]["motor.alpha,motor.beta"]
    assert info["stamps"] == {"backwards": 0, "repeated": 0, "zero": 0}


def test_bags_with_bad_stamps_are_counted(tmp_path, run):
    received = ns(len(run.t))
    stamps = list(received)
    stamps[10] = stamps[9]  # repeated
    stamps[20], stamps[21] = stamps[21], stamps[20]  # one goes backwards
    stamps[30] = 0  # a publisher that did not stamp this one
    bag = write_bag(tmp_path / "b", "mcap", received, run.measured, extra_topic=False,
                    header_ns=stamps)
    log = load_log(bag, RATE)
    assert log.stamps == (1, 1, 1)
    assert "1 stamps went backwards, 1 stamps repeated, 1 stamps were zero (left out)" in \
        log.note
    info = inspect_log(log, cfg())
    assert info["stamps"] == {"backwards": 1, "repeated": 1, "zero": 1}
    assert load_log(bag, RATE, LogOptions(time="receive")).stamps == (0, 0, 0)


def test_bad_and_hostile_bags_fail_in_one_line(tmp_path, run):
    bag = write_ros1_bag(tmp_path / "good.bag", ns(len(run.t)), run.measured, run.u)
    cut = tmp_path / "truncated.bag"
    cut.write_bytes(bag.read_bytes()[: bag.stat().st_size // 2])
    with pytest.raises(LogError, match="truncated.bag: cannot read the bag"):
        load_log(cut, RATE)
    fake = tmp_path / "fake.bag"
    fake.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 100)
    with pytest.raises(LogError, match="fake.bag: cannot read the bag"):
        load_log(fake, RATE)
    mcap = write_tf_bag(tmp_path / "tf", ns(10), run.measured[:10])
    (f,) = mcap.glob("*.mcap")
    f.write_bytes(f.read_bytes()[:-200])  # the summary and footer are gone
    with pytest.raises(LogError, match="cannot read the bag"):
        load_log(f, RATE, LogOptions(topic="/amcl_pose"))
    with pytest.raises(LogError, match="/wheel_cmd is .*Float32MultiArray.*--topic needs"):
        load_log(bag, RATE, LogOptions(topic="/wheel_cmd"))
    with pytest.raises(LogError, match="no topic '/cmd_vel' in the bag"):
        load_log(bag, RATE, LogOptions(voltage_topic="/cmd_vel"))
    with pytest.raises(LogError, match="apply to bags, not CSV"):
        load_log(tmp_path / "x.csv", RATE, LogOptions(frame="base_link"))
    both = tmp_path / "both.csv"
    both.write_text(to_csv(step_log(run)))
    with pytest.raises(LogError, match="--step-target given, but the log holds its own set"):
        load_log(both, RATE, LogOptions(step_target=(1.0, 0.0, 0.0)))
    with pytest.raises(LogError, match="--end .* must be after --start"):
        LogOptions(start=2.0, end=1.0)
    with pytest.raises(LogError, match="--command-scale must be a positive"):
        LogOptions(command_scale=-1.0)
    with pytest.raises(LogError, match="--columns takes NAME=HEADER"):
        from sim.robotlog import parse_columns

        parse_columns("t:time")


def test_pwm_counts_need_a_scale(tmp_path, run):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tests.bags import STORE
    from tests.bags import T as TYPES

    path = tmp_path / "pwm"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        pc = w.add_connection("/pose", "geometry_msgs/msg/Pose2D", typestore=STORE)
        cc = w.add_connection("/pwm", "std_msgs/msg/Int16MultiArray", typestore=STORE)
        layout = TYPES["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        for k, s in enumerate(ns(20)):
            x, y, th = (float(v) for v in run.measured[k])
            w.write(pc, s, STORE.serialize_cdr(TYPES["geometry_msgs/msg/Pose2D"](
                x=x, y=y, theta=th), "geometry_msgs/msg/Pose2D"))
            w.write(cc, s, STORE.serialize_cdr(TYPES["std_msgs/msg/Int16MultiArray"](
                layout=layout, data=np.array([100, -200, 300], dtype=np.int16)),
                "std_msgs/msg/Int16MultiArray"))
    with pytest.raises(LogError, match="counts, e.g. PWM duty.*--command-scale"):
        load_log(path, RATE, LogOptions(voltage_topic="/pwm"))
    log = load_log(path, RATE, LogOptions(voltage_topic="/pwm", command_scale=0.01))
    np.testing.assert_allclose(log.voltages, np.tile([1.0, -2.0, 3.0], (20, 1)))
    assert "/pose has no header: receive times used" in log.note
