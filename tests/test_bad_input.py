"""Bad input on the command line: one line on stderr and exit status 2, never a traceback
or a hang. The cases the issue found, then property tests over ``--set`` values and
over preset files."""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.cli import main
from sim.config import override_keys
from sim.export import export
from tests.helpers import cfg

NBSP = "\u00a0"
ARABIC_12 = "\u0661\u0662"


def run(*argv: str) -> tuple[int, str, str]:
    """``omnituner argv`` in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse's own errors
            code = exc.code if isinstance(exc.code, int) else 2
    return code, out.getvalue(), err.getvalue()


def one_line_error(code: int, err: str) -> bool:
    return code == 2 and err.count("\n") == 1 and err.endswith("\n") and \
        "Traceback" not in err and len(err) < 600


def huge_int_preset(tmp: Path) -> str:
    text = export(cfg(), "huge", "json").replace('"rollers": 22', '"rollers": ' + "9" * 5000)
    path = tmp / "huge.json"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("argv, match", [
    (["kinematics", "--theta", "nan"], "must be a finite number"),
    (["kinematics", "--theta", "inf"], "must be a finite number"),
    (["kinematics", "--theta", "-inf"], "expected one argument"),
    (["kinematics", "--theta", "1e300"], "--theta must be between"),
    (["simulate", "--set", "robot.inertia=1e-300"], "robot.inertia must be between"),
    (["analyze", "--set", "robot.mass=1e-300"], "robot.mass must be between"),
    (["runout", "--radius-mm", "30", "--rollers", "3-1000000000000"], "between 3 and 200"),
    (["runout", "--radius-mm", "30", "--rollers", "30-8"], "upwards"),
    (["runout", "--radius-mm", "30", "--rollers", "9" * 5000], "--rollers must be a count"),
    (["simulate", "--preset", "/dev/zero"], "not a regular file"),
    (["simulate", "--preset", "/dev/urandom"], "not a regular file"),
    (["preset", "validate", "/dev/zero"], "not a regular file"),
    (["preset", "validate", "/dev/stdin"], "/dev/stdin"),
    (["simulate", "--set", "controller.position.kp=1_0"], "must be a number (got '1_0')"),
    (["simulate", "--set", f"controller.position.kp=60{NBSP}"], "must be a number"),
    (["simulate", "--set", f"controller.position.kp={ARABIC_12}"], "must be a number"),
    (["simulate", "--set", "plant.substeps=" + "9" * 5000], "plant.substeps must be an integer"),
    (["simulate", "--set", "controller.position.kp=nan"], "must be a finite number"),
    (["simulate", "--set", "robot.wheel_angles_deg=0,110,1_0"], "must be a number"),
    (["kinematics", "--theta", ARABIC_12], "must be a number"),
    (["runout", "--radius-mm", "1_0", "--rollers", "12"], "must be a number"),
    (["serve", "--port", "8_0"], "--port"),
    (["simulate", "--set", "step.duration=20", "--set", "controller.rate_hz=500",
      "--set", "plant.substeps=200"], "integration steps, over the budget"),
    (["preset", "export", "robopersia-2005", "--format", "c", "-o", "/nonexistent/dir/x.h"],
     "no such folder"),
])
def test_each_bad_input_is_one_line_and_exit_2(argv, match):
    code, _, err = run(*argv)
    assert one_line_error(code, err), (code, err)
    assert match in err, err


def test_a_preset_with_a_5000_digit_integer(tmp_path):
    path = huge_int_preset(tmp_path)
    for argv in (["preset", "validate", path], ["simulate", "--preset", path]):
        code, _, err = run(*argv)
        assert one_line_error(code, err) and "number too long" in err, err


def test_export_never_creates_folders(tmp_path):
    code, _, err = run("preset", "export", "robopersia-2005", "--format", "c", "-o",
                       str(tmp_path / "new" / "dir" / "x.h"))
    assert one_line_error(code, err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [
    ["preset", "validate", "{fifo}"], ["simulate", "--preset", "{fifo}"],
    ["preset", "validate", "/dev/urandom"], ["serve", "--host", "999.1.1.1"],
    ["serve", "--host", "8.8.8.8", "--port", "18998"],
])
def test_what_used_to_hang_fails_at_once(tmp_path, argv):
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    argv = [a.replace("{fifo}", str(fifo)) for a in argv]
    out = subprocess.run([sys.executable, "-m", "app.cli", *argv], capture_output=True,
                         text=True, timeout=30, stdin=subprocess.PIPE)
    assert one_line_error(out.returncode, out.stderr), out.stderr


# --- properties ------------------------------------------------------------------------

KEYS = override_keys()
number_like = st.one_of(
    st.integers(-10**40, 10**40).map(str), st.floats(allow_nan=True).map(repr),
    st.text(alphabet="0123456789_.-+eE ", max_size=30),
    st.text(alphabet="0123456789\u0660\u0661\u06f1\uff11\u00a0\u2009,.", max_size=12),
    st.sampled_from(["on", "off", "true", "nan", "inf", "-inf", "1e309", "0x10", "", " ",
                     "pymunk", "exact", "paper", "projection", "0,110,-110", "0,0,0",
                     "9" * 5000, "1" + "0" * 400]),
    st.text(max_size=40))


@settings(max_examples=400, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(KEYS), value=number_like)
def test_any_set_value_gives_exit_0_or_one_line_and_exit_2(key, value):
    code, _, err = run("kinematics", "--set", f"{key}={value}")
    assert code == 0 or one_line_error(code, err), (key, value, code, err)


def _valid_doc() -> dict:
    return json.loads(export(cfg(), "base", "json"))


json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10**60, 10**60),
              st.floats(allow_nan=False), st.text(max_size=20)),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                 max_size=4),
    max_leaves=10)


@st.composite
def preset_files(draw) -> bytes:
    doc = _valid_doc()
    kind = draw(st.sampled_from(["field", "section", "top", "bytes", "bigint", "truncate"]))
    if kind == "field":
        section = draw(st.sampled_from(sorted(doc["config"])))
        key = draw(st.sampled_from(sorted(doc["config"][section])))
        doc["config"][section][key] = draw(json_values)
    elif kind == "section":
        doc["config"][draw(st.sampled_from(["robot", "plant", "step", "x"]))] = \
            draw(json_values)
    elif kind == "top":
        doc[draw(st.sampled_from(["schema", "name", "note", "metrics", "config", "x"]))] = \
            draw(json_values)
    elif kind == "bytes":
        return draw(st.binary(max_size=300))
    elif kind == "bigint":
        section = draw(st.sampled_from(["robot", "controller", "plant"]))
        key = draw(st.sampled_from(sorted(k for k, v in doc["config"][section].items()
                                          if not isinstance(v, (dict, list)))))
        text = json.dumps(doc).replace(f'"{key}": {json.dumps(doc["config"][section][key])}',
                                       f'"{key}": ' + "7" * draw(st.integers(20, 6000)), 1)
        return text.encode()
    else:
        full = json.dumps(doc)
        return full[:draw(st.integers(0, len(full)))].encode()
    return json.dumps(doc).encode()


@settings(max_examples=300, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(data=preset_files())
def test_any_preset_file_gives_exit_0_or_one_line_and_exit_2(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "p.json"
        path.write_bytes(data)
        for argv in (["preset", "validate", str(path)], ["kinematics", "--preset", str(path)]):
            code, _, err = run(*argv)
            assert code == 0 or one_line_error(code, err), (argv, code, err)
