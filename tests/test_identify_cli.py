"""``omnituner identify``: the JSON contract, presets, plain output, one-line errors."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from sim import simulate
from sim.library import PresetLibrary
from sim.robotlog import make_log, to_csv
from tests.bags import write_bag
from tests.helpers import cfg

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "static" / "example-log.csv"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def example_json():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["identify", str(EXAMPLE), "--json"]) == 0
    return json.loads(buf.getvalue())


def test_the_shipped_example_log_is_labelled_as_simulated():
    head = EXAMPLE.read_text().splitlines()[:4]
    assert "SIMULATED, not a real robot" in head[0]
    assert "python scripts/make_example_log.py" in head[1]


def test_json_has_the_issue_keys(example_json):
    doc = example_json
    assert set(doc) >= {"fitted", "initial", "identifiable", "warnings", "fit", "samples"}
    assert set(doc["fitted"]) == {"motor.alpha", "motor.beta", "plant.camera_latency"}
    for e in doc["fitted"].values():
        assert set(e) == {"value", "std", "ci95"} and len(e["ci95"]) == 2
        assert e["ci95"][0] <= e["value"] <= e["ci95"][1]
    assert set(doc["fit"]["rms"]) == set(doc["fit"]["nrmse"]) == {"x", "y", "theta"}
    assert doc["initial"] == {"motor.alpha": 1.4543, "motor.beta": 9.094,
                              "plant.camera_latency": 0}
    assert doc["samples"] == 151 and doc["identifiable"] is True
    # the example was made by the pymunk plant with alpha 1.2, beta 11.5, 2 frames late
    assert doc["fitted"]["motor.alpha"]["value"] == pytest.approx(1.2, rel=0.03)
    assert doc["fitted"]["motor.beta"]["value"] == pytest.approx(11.5, rel=0.03)
    assert doc["fitted"]["plant.camera_latency"]["value"] == 2


def test_save_preset_stores_the_fitted_values_and_a_note(tmp_path, capsys):
    code, out, err = run(capsys, "identify", EXAMPLE, "--presets", tmp_path,
                         "--save-preset", "our-robot", "--json")
    assert code == 0
    doc = json.loads(out)
    saved = PresetLibrary(tmp_path).read("our-robot")
    c = saved["config"]
    assert c.motor.alpha == doc["fitted"]["motor.alpha"]["value"]
    assert c.motor.beta == doc["fitted"]["motor.beta"]["value"]
    assert c.plant.camera_latency == 2
    assert c.controller == cfg().controller  # the gains are the preset's
    assert "example-log.csv" in saved["note"] and "rms" in saved["note"]
    # the saved preset reproduces the log: identify against it moves nothing
    code, out, _ = run(capsys, "identify", EXAMPLE, "--presets", tmp_path, "--preset",
                       "our-robot", "--json")
    again = json.loads(out)
    assert again["fitted"]["motor.alpha"]["value"] == pytest.approx(c.motor.alpha, rel=1e-4)
    # from the saved preset the simulation starts at the noise level (the catalogue's: 8 cm)
    assert again["fit"]["rms_initial"]["x"] < 0.002 and again["fit"]["rms"]["x"] < 0.001


def test_plain_output_is_a_short_table(capsys, example_json):
    code, out, _ = run(capsys, "identify", EXAMPLE)
    assert code == 0
    a = example_json["fitted"]["motor.alpha"]
    m = re.search(r"motor.alpha \[N/V\]\s+1.454 ->\s+([\d.]+)\s+± ([\d.]+)", out)
    assert float(m.group(1)) == pytest.approx(a["value"], abs=0.1 * a["std"])
    assert float(m.group(2)) == pytest.approx(a["std"], rel=0.05)
    assert "rms, voltages replayed:       x " in out and " mm" in out
    assert "rms, closed-loop simulation:  x " in out and len(out.splitlines()) < 15
    assert out.startswith("trust: ") and "Hold-out (25 % of the log)" in out


def test_not_identifiable_in_the_cli(capsys):
    code, out, _ = run(capsys, "identify", EXAMPLE, "--fit",
                       "motor.alpha,robot.mass,robot.inertia,plant.camera_latency", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["identifiable"] is False
    assert doc["fitted"]["robot.mass"] == {"value": None, "std": None, "ci95": None}
    assert any("robot.mass/motor.alpha" in w for w in doc["warnings"])
    assert doc["combinations"]["robot.mass/motor.alpha"]["value"] == pytest.approx(3 / 1.2,
                                                                                   rel=0.03)


def test_bag_with_topic_in_the_cli(tmp_path, capsys):
    r = simulate(cfg("plant.model=exact", "step.duration=1.5", "plant.camera_noise_pos=0.001"))
    ns = [1_000_000_000 + 20_000_000 * k for k in range(len(r.t))]
    bag = write_bag(tmp_path / "bag", "mcap", ns, r.measured, pose_topic="/vision/robot0")
    code, out, err = run(capsys, "identify", bag, "--topic", "/vision/robot0")
    assert code == 2 and "poses only, no commands and no set points" in err
    assert "--step-target X,Y,THETA" in err and out == ""  # never the preset's step
    target = ",".join(f"{v:g}" for v in r.config.step.target)
    code, out, _ = run(capsys, "identify", bag, "--topic", "/vision/robot0", "--step-target",
                       target, "--json")
    doc = json.loads(out)
    assert code == 0 and doc["log"]["messages"] == len(r.t)
    assert doc["fitted"]["motor.alpha"]["value"] == pytest.approx(1.4543, rel=0.01)


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = to_csv(make_log(np.arange(20) * 0.02, np.zeros((20, 3))))


@pytest.mark.parametrize(("name", "text", "args", "match"), [
    ("a.csv", "t,x,y\n0,0,0\n", [], "missing column 'theta'"),
    ("a.csv", "t,x,y,theta\n", [], "no data rows"),
    ("a.csv", "", [], "empty"),
    ("a.csv", "t,x,y,theta\n0,0,0,0\n0.02,zero,0,0\n", [], "'zero' is not a number"),
    ("a.csv", "t,x,y,theta\n0,0,0,0\n0.02,NaN,0,0\n", [], "not a finite number"),
    ("a.csv", "t,x,y,theta\n0,0,0,0\n0.04,0,0,0\n0.02,0,0,0\n", [], "time does not increase"),
    ("a.csv", GOOD, ["--start", "5"], "--start 5 s is after the log's end"),
    ("a.csv", GOOD, ["--fit", "robot.L"], "cannot fit 'robot.L'"),
    ("a.csv", GOOD, ["--topic", "/pose"], "apply to bags"),
    ("a.bin", "\x00\xff\xfe", [], "not a text file"),
])
def test_bad_logs_are_one_line_and_exit_2(tmp_path, capsys, name, text, args, match):
    p = tmp_path / name
    if name.endswith(".bin"):
        p.write_bytes(b"\xff\xfe\x00\x81")
    else:
        p.write_text(text)
    code, out, err = run(capsys, "identify", p, *args)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and err.startswith("omnituner: error:")
    assert match in err


def test_unknown_topic_and_missing_file_exit_2(tmp_path, capsys):
    r = simulate(cfg("plant.model=exact", "step.duration=0.5"))
    bag = write_bag(tmp_path / "bag", "sqlite3", [20_000_000 * k for k in range(len(r.t))],
                    r.measured)
    for argv, match in (([bag, "--topic", "/nope"], "no topic '/nope'"),
                        ([tmp_path / "gone.csv"], "no such file")):
        code, out, err = run(capsys, "identify", *argv)
        assert code == 2 and len(err.strip().splitlines()) == 1 and match in err
