"""Presets: round trip, exports (C compiles, YAML parses), hostile files, atomic saves."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim import PresetError, load_preset, simulate
from sim.config import from_dict, to_dict
from sim.errors import ExportError
from sim.export import export, export_c_header, export_ros_yaml
from sim.kinematics import b_pinv
from sim.library import PresetLibrary, check_name
from sim.presets import parse_preset_text, read_preset
from tests.helpers import cfg


@pytest.fixture
def library(tmp_path) -> PresetLibrary:
    return PresetLibrary(tmp_path / "presets")


def test_round_trip_json_gives_the_identical_result(library, tmp_path):
    config = cfg("plant.model=pymunk", "controller.position.kp=77.5",
                 "robot.wheel_angles_deg=0,100,-125", "plant.camera_noise_pos=0.001")
    text = export(config, "round-trip", "json", "a note")
    path = tmp_path / "rt.json"
    path.write_text(text)
    again = load_preset(str(path))
    assert again == config
    a, b = simulate(config), simulate(again)
    np.testing.assert_array_equal(a.pose, b.pose)
    np.testing.assert_array_equal(a.u, b.u)


def test_save_list_load(library):
    config = cfg("controller.position.kp=42")
    r = simulate(config)
    path = library.save("my tuning", config, "first try",
                        {a: m.to_dict() for a, m in r.metrics.items()})
    assert path.parent == library.folder and path.name == "my tuning.json"
    assert "my tuning" in library.names() and "robopersia-2005" in library.names()
    doc = library.read("my tuning")
    assert doc["config"] == config and doc["note"] == "first try"
    assert doc["metrics"]["x"]["overshoot_pct"] == pytest.approx(r.metrics["x"].overshoot_pct)
    assert doc["saved_at"].endswith("+00:00")
    with pytest.raises(PresetError, match="built-in"):
        library.save("robopersia-2005", config)


@pytest.mark.parametrize("name, match", [
    ("../evil", r"\.\."), ("a/b", "must not contain /"), ("..", r"\.\."), (".hidden", "dot"),
    ("", "needs a name"), ("x" * 65, "at most 64"), ("semi;colon", "may hold only"),
    ("back\\slash", "must not contain"), ("nul\x00", "must not contain"),
])
def test_hostile_names_are_refused(library, name, match):
    with pytest.raises(PresetError, match=match):
        library.save(name, cfg())
    assert not library.folder.exists() or list(library.folder.iterdir()) == []


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.text(min_size=0, max_size=80))
def test_no_name_writes_outside_the_folder(tmp_path_factory, name):
    root = tmp_path_factory.mktemp("lib")
    lib = PresetLibrary(root / "presets")
    try:
        path = lib.save(name, cfg())
    except PresetError:
        return
    assert path.resolve().parent == (root / "presets").resolve()
    assert [p.name for p in root.iterdir()] == ["presets"]
    assert check_name(name) == path.stem


def test_the_c_header_compiles_and_holds_the_values(tmp_path):
    if shutil.which("gcc") is None:
        pytest.skip("no gcc")
    config = cfg("controller.position.kp=61.25", "controller.heading.kd=0.35",
                 "controller.rate_hz=60", "robot.wheel_angles_deg=0,110,-110,180",
                 "controller.mapping=compensated")
    (tmp_path / "preset.h").write_text(export_c_header(config, 'my "odd" */ name'))
    (tmp_path / "main.c").write_text("""
#include <stdio.h>
#include "preset.h"
int main(void) {
    int i, j;
    printf("%.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %d %d\\n", OT_POSITION_KP, OT_POSITION_KD,
           OT_POSITION_LIMIT, OT_HEADING_KP, OT_HEADING_KD, OT_HEADING_LIMIT,
           OT_CONTROL_PERIOD, OT_SUPPLY_VOLTAGE, OT_N_WHEELS, OT_MAPPING);
    for (i = 0; i < OT_N_WHEELS; i++) printf("%.9g ", OT_WHEEL_ANGLES_DEG[i]);
    printf("\\n");
    for (i = 0; i < OT_N_WHEELS; i++) for (j = 0; j < 3; j++) printf("%.9g ", OT_B_PINV[i][j]);
    printf("\\n");
    for (i = 0; i < OT_N_WHEELS; i++) for (j = 0; j < 3; j++)
        printf("%.9g ", OT_MAPPING_MATRIX[i][j] + OT_COMPENSATION_MATRIX[i][j]);
    printf("\\n%.9g %.9g\\n", OT_CONTROL_RATE, OT_WHEEL_DISTANCE);
    return 0;
}
""")
    exe = tmp_path / "main"
    cc = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic",
                         "-o", str(exe), str(tmp_path / "main.c")], capture_output=True,
                        text=True)
    assert cc.returncode == 0, cc.stderr
    lines = subprocess.run([str(exe)], capture_output=True, text=True).stdout.splitlines()
    c = config.controller
    nums = [float(v) for v in lines[0].split()]
    want = [c.position.kp, c.position.kd, c.position.limit, c.heading.kp, c.heading.kd,
            c.heading.limit, c.period, config.motor.u_max, 4, 2]
    np.testing.assert_allclose(nums, want, rtol=1e-6)
    np.testing.assert_allclose([float(v) for v in lines[1].split()], [0, 110, -110, 180])
    np.testing.assert_allclose(np.array(lines[2].split(), dtype=float).reshape(4, 3),
                               b_pinv(config.robot.wheel_angles_deg, config.robot.L),
                               rtol=1e-6, atol=1e-9)
    assert [float(v) for v in lines[4].split()] == pytest.approx([60.0, 0.07], rel=1e-6)


def test_the_ros2_yaml_loads_and_holds_the_gains():
    config = cfg("controller.position.kp=61.25", "controller.heading.kp=7.5",
                 "robot.wheel_angles_deg=0,120,-120")
    doc = yaml.safe_load(export_ros_yaml(config, "sym", node="base_controller"))
    p = doc["base_controller"]["ros__parameters"]
    assert p["position"]["kp"] == 61.25 and p["heading"]["kp"] == 7.5
    assert p["control_period_s"] == pytest.approx(0.02) and p["mapping"] == "projection"
    assert p["wheel_angles_deg"] == [0.0, 120.0, -120.0]
    assert all(isinstance(v, float) for v in p["b_pinv"]) and len(p["b_pinv"]) == 9
    np.testing.assert_allclose(np.reshape(p["b_pinv"], (3, 3)),
                               b_pinv((0, 120, -120), 0.07), rtol=1e-7, atol=1e-9)
    with pytest.raises(ExportError, match="node name"):
        export_ros_yaml(config, "x", node="bad node")


def _valid_doc() -> dict:
    return json.loads(export(cfg(), "base", "json"))


hostile_values = st.one_of(
    st.none(), st.booleans(), st.integers(-10**30, 10**30), st.floats(allow_nan=True),
    st.text(max_size=20), st.lists(st.integers(), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3))


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_hostile_presets_give_a_clear_error_never_a_crash(data):
    doc = _valid_doc()
    kind = data.draw(st.sampled_from(["field", "section", "top", "truncate", "garbage"]))
    if kind == "field":
        section = data.draw(st.sampled_from(sorted(doc["config"])))
        keys = sorted(doc["config"][section])
        key = data.draw(st.sampled_from(keys))
        doc["config"][section][key] = data.draw(hostile_values)
        text = json.dumps(doc, allow_nan=True)
    elif kind == "section":
        doc["config"][data.draw(st.sampled_from(["robot", "motor", "bogus"]))] = \
            data.draw(hostile_values)
        text = json.dumps(doc, allow_nan=True)
    elif kind == "top":
        doc[data.draw(st.sampled_from(["schema", "name", "note", "metrics", "extra"]))] = \
            data.draw(hostile_values)
        text = json.dumps(doc, allow_nan=True)
    elif kind == "truncate":
        full = json.dumps(doc)
        text = full[:data.draw(st.integers(0, len(full) - 1))]
    else:
        text = data.draw(st.text(max_size=200))
    try:
        out = parse_preset_text(text, "hostile.json")
    except PresetError as exc:
        msg = str(exc)
        assert msg.startswith("hostile.json: ") and len(msg) < 400 and "\n" not in msg
        return
    # what was accepted is a whole config that survives its own round trip
    assert from_dict(to_dict(out["config"])) == out["config"]


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d["config"]["robot"].update(mass=-3.0), "config.robot.mass must be between 0.2"),
    (lambda d: d["config"]["robot"].update(wheel_angles_deg=[0, 0, 0]), "singular"),
    (lambda d: d["config"]["controller"]["position"].update(kp="sixty"),
     "controller.position.kp must be a number"),
    (lambda d: d["config"]["robot"].update(wings=2), "unknown field robot.wings"),
    (lambda d: d.update(schema="omnituner.preset/2"), "schema"),
    (lambda d: d["config"]["robot"].update(mass=1e400), "finite"),
    (lambda d: d.update(name="n" * 300), "longer than 200"),
])
def test_each_bad_field_is_named(mutate, match):
    doc = _valid_doc()
    mutate(doc)
    text = json.dumps(doc).replace("Infinity", "1e400")
    with pytest.raises(PresetError, match=match):
        parse_preset_text(text, "bad.json")


def test_nan_and_huge_nesting_are_refused():
    with pytest.raises(PresetError, match="NaN"):
        parse_preset_text('{"schema": "omnituner.preset/1", "config": {"robot": '
                          '{"mass": NaN}}}', "x")
    with pytest.raises(PresetError):
        parse_preset_text("[" * 100_000 + "]" * 100_000, "deep")
    with pytest.raises(PresetError, match="larger than"):
        parse_preset_text(" " * 2_000_000, "big")


def test_a_save_that_fails_midway_leaves_the_old_file(library, monkeypatch):
    library.save("keep", cfg("controller.position.kp=11"))
    before = (library.folder / "keep.json").read_text()

    def boom(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(PresetError, match="No space left"):
        library.save("keep", cfg("controller.position.kp=99"))
    assert (library.folder / "keep.json").read_text() == before
    assert [p.name for p in library.folder.iterdir()] == ["keep.json"]  # no temp left


SAVER = """
import sys
from sim.library import PresetLibrary
from sim import load_preset
lib = PresetLibrary(sys.argv[1])
configs = [load_preset("robopersia-2005", [f"controller.position.kp={k}"]) for k in (10, 90)]
print("ready", flush=True)
i = 0
while True:
    lib.save("busy", configs[i % 2], "x" * 9000)
    i += 1
"""

#: Kills that must land while a save is between its temporary file and the rename.
KILLS_MID_WRITE = 5


def _temporaries(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".tmp-"))


def test_a_save_killed_midway_leaves_a_readable_library(library):
    """SIGKILL a process that saves in a loop the moment its temporary file appears, until
    five kills have landed mid-write (a temporary is left behind). Each time the preset
    reads whole, every visible preset parses, and the next library removes the
    temporary, and only it."""
    library.save("busy", cfg())
    landed = attempts = 0
    while landed < KILLS_MID_WRITE:
        attempts += 1
        assert attempts <= 60, f"only {landed} of {attempts} kills landed mid-write"
        proc = subprocess.Popen([sys.executable, "-c", SAVER, str(library.folder)],
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + 20
        while not _temporaries(library.folder) and time.monotonic() < deadline:
            pass  # busy-wait: the kill must follow the temporary's creation at once
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
        left = _temporaries(library.folder)
        landed += bool(left)
        doc = read_preset(library.folder / "busy.json")
        assert doc["config"].controller.position.kp in (10.0, 90.0, 60.0)
        for p in library.folder.glob("*.json"):
            if not p.name.startswith("."):
                json.loads(p.read_text())  # every visible preset file is whole
        again = PresetLibrary(library.folder)  # a new library (a server start, say)
        assert again.removed_temporaries == len(left)
        assert _temporaries(library.folder) == []
    assert library.user_names() == ["busy"]


def test_a_temporary_being_written_is_not_removed(library):
    """Only the temporary of a dead writer goes: one whose lock is held stays."""
    import fcntl

    library.folder.mkdir(parents=True)
    live = library.folder / ".tmp-live.json"
    with open(live, "w") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        (library.folder / ".tmp-dead.json").write_text("{")
        assert PresetLibrary(library.folder).removed_temporaries == 1
        assert _temporaries(library.folder) == [".tmp-live.json"]


def test_saved_files_are_readable_by_all_less_the_umask(library):
    old = os.umask(0o022)
    try:
        path = library.save("shared", cfg())
        assert path.stat().st_mode & 0o777 == 0o644
        os.umask(0o077)
        path = library.save("private", cfg())
        assert path.stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)


@pytest.mark.parametrize("name", ["Robopersia-2005", "ROBOPERSIA-2005", " robopersia-2005 ",
                                  "Symmetric-120"])
def test_built_in_names_are_refused_in_any_case(library, name):
    with pytest.raises(PresetError, match="built-in"):
        library.save(name, cfg())
    assert not library.folder.exists() or list(library.folder.iterdir()) == []


def test_the_page_reads_only_names_the_library_lists(library, tmp_path):
    library.save("mine", cfg("controller.position.kp=33"))
    assert library.read_name("mine")["config"].controller.position.kp == 33
    assert library.read_name("robopersia-2005")["name"]
    outside = tmp_path / "outside.json"
    outside.write_text(export(cfg(), "outside", "json"))
    for bad in (str(outside), "/etc/passwd", "/dev/zero", "../presets/mine", "mine.json",
                str(library.folder / "mine.json"), "x" * 5000):
        with pytest.raises(PresetError, match="no preset named"):
            library.read_name(bad)


@pytest.mark.parametrize("make", ["fifo", "dev", "dir", "big", "socket"])
def test_special_files_are_refused_at_once_without_reading(tmp_path, make):
    import socket

    path = tmp_path / "p.json"
    if make == "fifo":
        os.mkfifo(path)
    elif make == "dev":
        path = "/dev/zero"
    elif make == "dir":
        path.mkdir()
    elif make == "big":
        path.write_bytes(b" " * 1_000_001)
    else:
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(path))
    # a blocking read of a FIFO without a writer would hang here; the test's own
    # deadline is the process timeout of the suite
    with pytest.raises(PresetError, match="not a regular file|larger than"):
        read_preset(path)


def test_cli_preset_commands(tmp_path, capsys):
    from app.cli import main

    lib = tmp_path / "lib"
    PresetLibrary(lib).save("mine", cfg("controller.position.kp=33"))
    assert main(["preset", "list", "--presets", str(lib), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["presets"]
    assert {"name": "mine", "kind": "saved"} in rows
    assert main(["preset", "show", "mine", "--presets", str(lib), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["config"]["controller"]["position"]["kp"] == 33
    out = tmp_path / "mine.h"
    assert main(["preset", "export", "mine", "--presets", str(lib), "--format", "c", "-o",
                 str(out)]) == 0
    assert "OT_POSITION_KP = 33.0f" in out.read_text()
    assert main(["simulate", "--preset", "mine", "--presets", str(lib), "--json",
                 "--set", "plant.model=exact", "--set", "step.duration=0.5"]) == 0
    capsys.readouterr()
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "omnituner.preset/1", "config": {"robot": {"mass": -1}}}')
    assert main(["preset", "validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "robot.mass must be between" in err and err.count("\n") == 1
    assert main(["preset", "validate", str(lib / "mine.json")]) == 0
    assert main(["kinematics", "--preset", str(bad)]) == 2
