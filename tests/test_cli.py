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
    doc = json.loads(out)
    assert all(u == [3.0, 3.0, 3.0] for u in doc["u"])
    assert doc["open_loop"] is True and doc["voltages"] == [3.0, 3.0, 3.0]
    assert "metrics" not in doc  # no target without a controller


def test_simulate_open_loop_text_has_no_target_or_mapping(capsys):
    """Without a controller the target and the mapping mean nothing: not printed."""
    code, out, _ = run(capsys, "simulate", "--open-loop", "--voltages", "6,-4,2.5", "--set",
                       "step.duration=1", "--set", "plant.model=exact")
    assert code == 0
    assert "target" not in out and "mapping" not in out and "overshoot" not in out
    assert "6, -4, 2.5 V held for 1 s" in out and "final" in out and "start" in out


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


def test_runout_shows_the_true_value_where_the_formula_fails(capsys):
    """30 rollers on R 30 mm, c 2 mm: the 4 mm gap is wider than a roller; the true
    run-out is 0.0666 mm, the formula's 0.0217 mm is shown beside it with a note."""
    code, out, _ = run(capsys, "runout", "--radius-mm", "30", "--rollers", "30", "--json")
    doc = json.loads(out)
    assert code == 0
    assert doc["runout_mm"] == pytest.approx(0.0666, abs=5e-5)
    assert doc["runout_mm"] == pytest.approx(doc["numeric_mm"], rel=1e-6)
    assert doc["formula_mm"] == pytest.approx(0.0217, abs=5e-5)
    assert doc["formula_applies"] is False and "does not apply" in doc["note"]
    code, out, _ = run(capsys, "runout", "--radius-mm", "30", "--rollers", "22", "--json")
    doc = json.loads(out)
    assert doc["formula_applies"] is True and doc["note"] is None
    assert doc["runout_mm"] == pytest.approx(doc["formula_mm"], rel=1e-9)
    code, out, _ = run(capsys, "runout", "--radius-mm", "30", "--rollers", "20-30", "--json")
    rows = {r["rollers"]: r for r in json.loads(out)["table"]}
    assert rows[30]["runout_mm"] == pytest.approx(0.0666, abs=5e-5)
    assert rows[30]["formula_mm"] == pytest.approx(0.0217, abs=5e-5)
    assert [n for n, r in rows.items() if not r["formula_applies"]] == list(range(24, 31))
    code, out, _ = run(capsys, "runout", "--radius-mm", "30", "--rollers", "30")
    assert "run-out 0.0666 mm" in out and "0.0217 mm" in out and "does not apply" in out
    code, out, _ = run(capsys, "runout", "--radius-mm", "30", "--rollers", "20-30")
    line30 = next(line for line in out.splitlines() if line.split()[:1] == ["30"])
    assert "0.0666 mm" in line30 and "0.0217 mm" in line30 and line30.endswith("*")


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
