"""Path tracking: the PD with a moving set point, checked against a hand-written loop,
closed-form ramp lags, and one-line errors for bad path files."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from app.cli import main
from sim.dynamics import world_accel
from sim.simulate import simulate
from sim.track import PathError, builtin_path, parse_path_csv, read_path_csv, track
from tests.helpers import cfg

WAYPOINTS = "t,x,y,theta\n0,0,0,0\n0.6,0.25,0.05,0.3\n1.4,0.3,0.4,-0.2\n2.0,-0.1,0.3,0.4\n"


def run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse refused a flag's value (one line, exit 2)
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def hand_loop(config, way_t, way_p):
    """The digital PD along linearly interpolated waypoints, written out again, on the
    reference equations of motion (sim.dynamics) integrated by solve_ivp."""
    c, m, r = config.controller, config.motor, config.robot
    T, n = c.period, config.samples + 1
    a = np.radians(r.wheel_angles_deg)
    D = np.column_stack([-np.sin(a), np.cos(a)])  # drive directions, body frame

    def ref(t):
        return np.array([np.interp(t, way_t, way_p[:, j]) for j in range(3)])

    s = np.concatenate([ref(0.0), np.zeros(3)])
    on_error = c.derivative == "error"
    prev = None
    poses = []
    for k in range(n):
        z = s[:3].copy()
        poses.append(z)
        rk, rn = ref(k * T), ref((k + 1) * T)
        e = rk - z
        e[2] = math.atan2(math.sin(e[2]), math.cos(e[2]))
        if prev is None:
            prev = np.zeros(3) if on_error else z
        if on_error:
            d = (e - prev) / T
            d[2] = math.atan2(math.sin(e[2] - prev[2]), math.cos(e[2] - prev[2])) / T
            prev = e
        else:
            d = -(z - prev) / T
            d[2] = -math.atan2(math.sin(z[2] - prev[2]), math.cos(z[2] - prev[2])) / T
            prev = z
        F = c.position.kp * e[:2] + c.position.kd * d[:2]
        F *= min(1.0, c.position.limit / max(np.hypot(*F), 1e-300))
        W = np.clip(c.heading.kp * e[2] + c.heading.kd * d[2], -c.heading.limit,
                    c.heading.limit)
        th = z[2]
        Rt = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
        U = D @ (Rt @ F) + W
        if c.feedforward:
            vb = Rt @ ((rn[:2] - rk[:2]) / T)
            U += m.beta / m.alpha * (D @ vb + r.L * (rn[2] - rk[2]) / T)
        U = np.clip(U, -m.u_max, m.u_max)
        if k == n - 1:
            break

        def rhs(_t, x, U=U):
            return np.concatenate([x[3:], world_accel(config, x[:3], x[3:], U, "exact")])

        s = solve_ivp(rhs, (0.0, T), s, rtol=1e-11, atol=1e-13, method="DOP853").y[:, -1]
    return np.array(poses)


@pytest.mark.parametrize("overrides", [
    (),
    ("controller.derivative=error", "controller.feedforward=on"),
    ("controller.feedforward=on", "controller.position.limit=4"),
])
def test_tracking_equals_a_hand_written_loop(tmp_path, capsys, overrides):
    f = tmp_path / "path.csv"
    f.write_text(WAYPOINTS)
    sets = ["plant.model=exact", "step.duration=2.5", *overrides]
    argv = ["track", "--path", str(f), "--json"]
    for s in sets:
        argv += ["--set", s]
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == {"t", "pose", "reference", "u", "error", "saturated_pct"}
    assert set(doc["error"]) == {"rms_mm", "max_mm", "heading_rms_deg"}
    way = np.array([[float(v) for v in line.split(",")] for line in
                    WAYPOINTS.splitlines()[1:]])
    expected = hand_loop(cfg(*sets), way[:, 0], way[:, 1:])
    pose = np.array(doc["pose"])
    assert pose.shape == expected.shape == (126, 3)
    assert np.max(np.hypot(*(pose - expected)[:, :2].T)) < 1e-6
    assert np.max(np.abs(pose - expected)[:, 2]) < 1e-6
    # the set point: the waypoints interpolated, held after the last one (t = 2 s)
    t = np.array(doc["t"])
    ref = np.array(doc["reference"])
    np.testing.assert_allclose(ref[t >= 2.0], np.tile(way[-1, 1:], (int(np.sum(t >= 2.0)), 1)))
    np.testing.assert_allclose(ref[30], [0.25, 0.05, 0.3])  # t = 0.6 s, a waypoint


def test_reported_errors_equal_the_ones_of_the_returned_traces(capsys):
    code, out, _ = run(capsys, "track", "--path", "figure8", "--size", "0.8", "--period", "3",
                       "--set", "plant.model=exact", "--set", "step.duration=7", "--json")
    assert code == 0
    doc = json.loads(out)
    pose, ref, u = np.array(doc["pose"]), np.array(doc["reference"]), np.array(doc["u"])
    assert len(doc["t"]) == 351 and u.shape == (351, 3)
    dist = np.hypot(pose[:, 0] - ref[:, 0], pose[:, 1] - ref[:, 1])
    assert doc["error"]["rms_mm"] == pytest.approx(1000 * np.sqrt(np.mean(dist**2)), rel=1e-12)
    assert doc["error"]["max_mm"] == pytest.approx(1000 * dist.max(), rel=1e-12)
    dth = np.angle(np.exp(1j * (ref[:, 2] - pose[:, 2])))
    assert doc["error"]["heading_rms_deg"] == pytest.approx(
        np.degrees(np.sqrt(np.mean(dth**2))), rel=1e-9, abs=1e-12)
    sat = np.mean(np.any(np.abs(u) >= 12.0 - 1e-9, axis=1)) * 100
    assert doc["saturated_pct"] == pytest.approx(sat)
    assert doc["error"]["rms_mm"] > 1.0  # a moving set point is not tracked exactly


V_RAMP = 0.3  # [m/s]


@pytest.mark.parametrize("derivative, feedforward", [
    ("measurement", False), ("measurement", True), ("error", False), ("error", True)])
def test_ramp_lag_is_the_closed_form_one(derivative, feedforward):
    """Along body x from θ = 0 the robot does not couple (mirror symmetry), and at a
    steady speed v the force balance α ΣD_xD_x (F_x) = β ΣD_xD_x v gives the lag
    Kp e = (β/α) v (1 - feed-forward) + Kd v (derivative on the measurement only)."""
    c = cfg("plant.model=exact", "step.duration=5", f"controller.derivative={derivative}",
            f"controller.feedforward={'on' if feedforward else 'off'}")
    path = parse_path_csv(f"0,0,0,0\n10,{10 * V_RAMP},0,0\n")
    result = track(c, path)
    g, m = c.controller.position, c.motor
    lag = V_RAMP * ((0 if feedforward else m.beta / m.alpha)
                    + (g.kd if derivative == "measurement" else 0.0)) / g.kp
    e_end = result.reference[-1, 0] - result.pose[-1, 0]
    assert e_end == pytest.approx(lag, abs=2e-4)
    assert abs(result.pose[-1, 1]) < 1e-9 and abs(result.pose[-1, 2]) < 1e-9


def test_feedforward_changes_nothing_on_a_step():
    off = simulate(cfg("plant.model=exact"))
    on = simulate(cfg("plant.model=exact", "controller.feedforward=on"))
    np.testing.assert_array_equal(off.pose, on.pose)


def test_feedforward_reduces_the_error_on_a_circle():
    c = cfg("plant.model=exact", "step.duration=6")
    path = builtin_path("circle", 1.0, 4.0, c)
    off = track(c, path)
    on = track(cfg("plant.model=exact", "step.duration=6", "controller.feedforward=on"), path)
    assert on.rms_mm < 0.6 * off.rms_mm


@pytest.mark.parametrize("kind", ["circle", "square", "figure8"])
def test_builtin_paths_start_at_the_start_and_close_each_lap(kind):
    c = cfg("step.start=0.2,-0.1,0.5", "step.duration=5")
    path = builtin_path(kind, 0.8, 2.0, c)
    r = path.at([0.0, 1.0, 2.0, 4.0])
    np.testing.assert_allclose(r[0], [0.2, -0.1, 0.5], atol=1e-12)
    np.testing.assert_allclose(r[2], r[0], atol=1e-9)  # one lap later
    np.testing.assert_allclose(r[3], r[0], atol=1e-9)
    extent = path.pose[:, 0].max() - path.pose[:, 0].min()
    assert extent == pytest.approx(0.8, rel=1e-3)
    if kind == "circle":  # every point at the radius from the centre
        centre = np.array([0.2 - 0.4, -0.1])
        np.testing.assert_allclose(np.hypot(*(path.pose[:, :2] - centre).T), 0.4)
    if kind == "square":  # half a lap later: the opposite corner
        np.testing.assert_allclose(r[1, :2], [1.0, 0.7], atol=1e-12)


@pytest.mark.parametrize("content, message", [
    ("t,x,y\n0,0,0\n", "header must be t,x,y,theta"),
    ("t,x,y,theta\n0,0,0,0\n1,0,zero,0\n", "line 3: values must be numbers"),
    ("0,0,0,0\n1,0,0\n", "line 2: expected 4 values"),
    ("0,0,0,0\n1,0.1,0,0\n1,0.2,0,0\n", "waypoint times must increase"),
    ("t,x,y,theta\n", "no waypoints"),
    ("0,0,0,nan\n", "finite"),
    ("0,0,0,0\n1,500,0,0\n", "waypoint 2 has x = 500, outside -10 .. 10 m"),
    (b"\xff\xfe0,0", "not UTF-8"),
])
def test_bad_path_file_is_one_line_exit_2(tmp_path, capsys, content, message):
    f = tmp_path / "bad.csv"
    if isinstance(content, bytes):
        f.write_bytes(content)
    else:
        f.write_text(content)
    code, out, err = run(capsys, "track", "--path", str(f), "--set", "plant.model=exact")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    with pytest.raises(PathError, match=message.replace("+", r"\+")):
        read_path_csv(f)


@pytest.mark.parametrize("argv, message", [
    (["--path", "/no/such/path.csv"], "does not exist"),
    (["--path", "spiral"], "neither a built-in path"),
    (["--path", "circle", "--size", "0"], "--size must be a number > 0"),
    (["--path", "square", "--period", "nan"], "--period: must be a finite number"),
    (["--path", "square", "--period", "1_0"], "--period: must be"),
])
def test_bad_path_arguments_are_one_line_exit_2(capsys, argv, message):
    code, out, err = run(capsys, "track", *argv)
    assert code == 2 and out == "" and err.count("\n") == 1 and message in err


def test_feedforward_must_be_on_or_off(capsys):
    code, _, err = run(capsys, "track", "--path", "circle", "--set", "controller.feedforward=2")
    assert code == 2 and "controller.feedforward must be on or off" in err
