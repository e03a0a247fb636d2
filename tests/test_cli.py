"""The omnituner CLI: JSON contracts and one-line errors with exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from app.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_kinematics_json(capsys):
    code, out, _ = run(capsys, "kinematics", "--json", "--theta", "0.3")
    assert code == 0
    doc = json.loads(out)
    P, Bp = np.array(doc["P"]), np.array(doc["B_pinv"])
    assert P.shape == (3, 3) and Bp.shape == (3, 3)
    np.testing.assert_allclose(Bp @ P.T, np.eye(3), atol=1e-9)
    assert doc["condition_number"] == pytest.approx(1.6096, abs=1e-4)


def test_simulate_json(capsys):
    code, out, _ = run(capsys, "simulate", "--set", "plant.model=exact", "--set",
                       "step.duration=1.5", "--json")
    assert code == 0
    doc = json.loads(out)
    assert len(doc["t"]) == 76 and len(doc["pose"][0]) == 3 and len(doc["u"][0]) == 3
    assert doc["stable"] is True
    for axis in ("x", "y", "theta"):
        assert set(doc["metrics"][axis]) >= {"rise_time", "settling_time", "overshoot_pct",
                                             "peak", "steady_state_error"}


def test_simulate_open_loop_json(capsys):
    code, out, _ = run(capsys, "simulate", "--open-loop", "--voltages", "3,3,3", "--set",
                       "step.duration=0.5", "--set", "plant.model=exact", "--json")
    assert code == 0
    assert all(u == [3.0, 3.0, 3.0] for u in json.loads(out)["u"])


def test_simulate_text(capsys):
    code, out, _ = run(capsys, "simulate", "--set", "step.duration=1")
    assert code == 0 and "overshoot" in out and "plant pymunk" in out


def test_runout_json_and_table(capsys):
    code, out, _ = run(capsys, "runout", "--radius-mm", "30", "--rollers", "12", "--json")
    assert code == 0 and json.loads(out)["runout_mm"] == pytest.approx(0.569, abs=5e-4)
    code, out, _ = run(capsys, "runout", "--radius-mm", "30", "--rollers", "8-30", "--json")
    table = json.loads(out)["table"]
    assert [r["rollers"] for r in table] == list(range(8, 31))
    assert table[14]["runout_mm"] == pytest.approx(0.087, abs=5e-4)
    code, out, _ = run(capsys, "runout", "--radius-mm", "30", "--rollers", "8-30")
    assert code == 0 and "0.0869 mm" in out


@pytest.mark.parametrize("argv, match", [
    (["simulate", "--set", "controller.position.kpp=1"], "unknown key"),
    (["simulate", "--set", "robot.wheel_angles_deg=5,5,5"], "singular"),
    (["simulate", "--set", "robot.mass=-2"], "robot.mass must be between 0.2 and 100 kg"),
    (["simulate", "--preset", "/nonexistent/p.json"], "no such file"),
    (["simulate", "--open-loop"], "--voltages"),
    (["simulate", "--open-loop", "--voltages", "a,b"], "comma-separated"),
    (["runout", "--radius-mm", "30", "--rollers", "x"], "--rollers"),
    (["runout", "--radius-mm", "-3", "--rollers", "12"], "--radius-mm"),
    (["kinematics", "--theta", "abc"], "must be a number (got 'abc')"),
])
def test_errors_are_one_line_and_exit_2(capsys, argv, match):
    with pytest.raises(SystemExit) if argv[-1] == "abc" else _nothing() as exc:
        code = main(argv)
    code = exc.value.code if exc is not None and hasattr(exc, "value") else code
    err = capsys.readouterr().err
    assert code == 2
    assert match in err and err.count("\n") == 1 and "Traceback" not in err


class _nothing:
    def __enter__(self):
        return None

    def __exit__(self, *a):
        return False


def test_the_console_script_reports_without_a_traceback(tmp_path):
    bad = tmp_path / "p.json"
    bad.write_text("{not json")
    out = subprocess.run([sys.executable, "-m", "app.cli", "simulate", "--preset", str(bad)],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert "not valid JSON" in out.stderr and "Traceback" not in out.stderr
