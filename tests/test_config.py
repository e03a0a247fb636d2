"""Configuration: defaults, validation, dotted overrides, presets."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace

import pytest

from sim import (
    Config,
    ConfigError,
    MotorConfig,
    PresetError,
    RobotConfig,
    apply_overrides,
    from_dict,
    load_preset,
    to_dict,
)
from sim.config import override_keys
from sim.presets import builtin_dir


def test_defaults_are_the_paper_robot():
    c = Config()
    assert c.robot.wheel_angles_deg == (0.0, 110.0, -110.0)
    assert (c.robot.L, c.robot.mass, c.robot.inertia, c.robot.rollers) == (0.07, 3.0, 0.014, 22)
    assert c.controller.rate_hz == 50 and c.plant.substeps >= 20
    assert c.controller.derivative == "measurement"


def test_motor_defaults_are_the_catalogue_set_of_the_notes():
    m = MotorConfig.from_catalogue(14, 0.0134, 4.3, 30)
    assert m.alpha == pytest.approx(1.45, abs=0.01) and m.beta == pytest.approx(9.09, abs=0.01)
    assert m.top_speed == pytest.approx(1.9, abs=0.05)
    d = MotorConfig()
    assert d.alpha == pytest.approx(m.alpha, rel=1e-4) and d.beta == pytest.approx(m.beta, rel=1e-4)


@pytest.mark.parametrize("override, expect", [
    ("robot.wheel_angles_deg=0,120,-120", ("robot", "wheel_angles_deg", (0.0, 120.0, -120.0))),
    ("controller.position.kp=75", ("controller", "position", None)),
    ("plant.model=exact", ("plant", "model", "exact")),
    ("plant.roller_ripple=on", ("plant", "roller_ripple", True)),
    ("step.target=0.5,0.3,1.5708", ("step", "target", (0.5, 0.3, 1.5708))),
    ("robot.rollers=12", ("robot", "rollers", 12)),
])
def test_dotted_overrides(override, expect):
    c = apply_overrides(Config(), [override])
    section, name, value = expect
    if value is None:
        assert c.controller.position.kp == 75.0
    else:
        assert getattr(getattr(c, section), name) == value


@pytest.mark.parametrize("override, match", [
    ("controller.position.kpp=3", "unknown key controller.position.kpp; controller.position has"),
    ("nosuch=1", "unknown key nosuch"),
    ("controller.position=3", "is a section"),
    ("robot.mass=-1", "robot.mass must be between 0.2 and 100 kg"),
    ("robot.mass=nan", "robot.mass must be a finite number"),
    ("robot.mass=heavy", "robot.mass must be a number"),
    ("robot.rollers=2.5", "robot.rollers must be an integer"),
    ("plant.model=bullet", "plant.model must be one of pymunk, exact, paper"),
    ("plant.roller_ripple=maybe", "plant.roller_ripple must be on or off"),
    ("step.target=1,2", "step.target must be three numbers"),
    ("robot.wheel_angles_deg=0,90", "3 to 6 wheels"),
    ("robot.wheel_angles_deg=0,0,0", "singular"),
    ("robot.half_gap_mm=4.5", "leaves no roller"),
    ("controller.rate_hz=0", "controller.rate_hz must be between 5 and 500 Hz"),
    ("noequals", "KEY=VALUE"),
])
def test_bad_overrides_name_what_is_wrong(override, match):
    with pytest.raises(ConfigError, match=match):
        apply_overrides(Config(), [override])


def test_every_key_can_be_overridden_with_its_own_value():
    c = Config()
    d = to_dict(c)
    for key in override_keys(c):
        value = d
        for part in key.split("."):
            value = value[part]
        text = ",".join(map(str, value)) if isinstance(value, list) else str(value)
        assert apply_overrides(c, [f"{key}={text}"]) == c, key


def test_dict_round_trip_and_strictness():
    c = apply_overrides(Config(), ["robot.wheel_angles_deg=0,90,180,270", "plant.model=paper"])
    assert from_dict(json.loads(json.dumps(to_dict(c)))) == c
    with pytest.raises(ConfigError, match="unknown field robot.masss"):
        from_dict({"robot": {"masss": 3}})
    with pytest.raises(ConfigError, match="robot.mass must be a number"):
        from_dict({"robot": {"mass": "3"}})
    with pytest.raises(ConfigError, match="robot.rollers must be an integer"):
        from_dict({"robot": {"rollers": True}})


def test_ripple_needs_per_wheel_forces_and_walls_need_pymunk():
    with pytest.raises(ConfigError, match="roller_ripple"):
        apply_overrides(Config(), ["plant.model=paper", "plant.roller_ripple=on"])
    with pytest.raises(ConfigError, match="walls"):
        apply_overrides(Config(), ["plant.model=exact", "plant.walls=on"])


def test_builtin_presets():
    paper = load_preset("robopersia-2005")
    assert paper.robot.wheel_angles_deg == (0.0, 110.0, -110.0)
    sym = load_preset("symmetric-120", ["plant.model=exact"])
    assert sym.robot.wheel_angles_deg == (0.0, 120.0, -120.0) and sym.plant.model == "exact"
    assert replace(sym, robot=paper.robot, plant=paper.plant) == paper


def test_preset_files_are_data_and_are_checked(tmp_path):
    good = tmp_path / "mine.json"
    doc = json.loads((builtin_dir() / "robopersia-2005.json").read_text())
    doc["config"]["controller"]["position"]["kp"] = 42
    good.write_text(json.dumps(doc))
    assert load_preset(str(good)).controller.position.kp == 42
    bad = tmp_path / "bad.json"
    for text, match in [
        ("{", "not valid JSON"),
        ('{"schema": "other/1", "config": {}}', "schema"),
        ('{"schema": "omnituner.preset/1", "config": {"robot": {"mass": NaN}}}', "NaN"),
        ('{"schema": "omnituner.preset/1", "config": {"robot": {"mass": -3}}}',
         "config.robot.mass must be between 0.2 and 100 kg"),
        ('{"schema": "omnituner.preset/1", "config": {}, "extra": 1}', "unknown field 'extra'"),
        ('[1, 2]', "must be a JSON object"),
    ]:
        bad.write_text(text)
        with pytest.raises(PresetError, match=match):
            load_preset(str(bad))
    with pytest.raises(PresetError, match="no preset named"):
        load_preset("no-such-preset")


def test_sim_never_imports_the_gui():
    code = ("import sys, sim, sim.simulate, sim.runout, sim.dynamics; "
            "from sim import simulate, load_preset; "
            "simulate(load_preset('robopersia-2005', ['step.duration=0.1'])); "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('viser', 'app')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_robot_config_checks_each_field():
    with pytest.raises(ConfigError, match=r"robot.wheel_angles_deg\[1\] must be a finite"):
        RobotConfig(wheel_angles_deg=(0.0, math.inf, 10.0))
