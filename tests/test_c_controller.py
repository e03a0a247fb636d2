"""The exported C controller (``preset export --format c-controller``) in the loop.

Software in the loop: the generated ``omnituner_pd.c`` is compiled with
``gcc -std=c99 -Wall -Wextra -Werror -O2 -fsanitize=undefined`` into a shared library,
loaded with ctypes, and its step runs in place of :class:`sim.controller.PDController`
(``simulate(config, controller=...)``) on the ``exact`` plant, with the same camera
(latency, seeded noise). The true-pose trace must equal the Python run's within 1e-12 m
(double) and 1e-5 m (float), for 3, 4 and 6 wheels, every mapping, both derivative
settings, camera latency 0 and 2, a set-point change mid-run and a heading target across
±π.

UBSan and ctypes: the UBSan runtime (unlike ASan's) needs no LD_PRELOAD. A library
built with plain ``-fsanitize=undefined`` pulls in ``libubsan.so.1`` when python loads
it (gcc 12, Debian 12; ``-static-libubsan`` works as well). Its reports go to file
descriptor 2 and the run goes on (recoverable mode; ``UBSAN_OPTIONS`` set from python
would come too late, the runtime reads the process's initial environment), so each
test captures fd 2 (``capfd``) and fails on any ``runtime error:`` line.

No compiler: the tests skip with the reason outside CI and fail under ``CI=true``
(``.ci/run`` installs Debian's ``gcc``).
"""

from __future__ import annotations

import ctypes
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from sim import load_preset, simulate
from sim.controller import PDController
from sim.export import C_CONTROLLER_FILES, export_c_controller

ROOT = Path(__file__).resolve().parent.parent
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-fsanitize=undefined"]

LAYOUTS = {  # asymmetric ones, so the compensated mapping's C is not zero
    3: "0,110,-110",
    4: "0,80,180,-100",
    6: "0,50,110,180,-110,-50",
}
START, TARGET = (0.0, 0.0, 3.0), (0.5, 0.3, -3.0)  # the short way crosses +-pi
SWITCH_AT, SECOND_TARGET = 75, (-0.2, 0.45, 2.9)  # at 1.5 s, back across +-pi
TOLERANCE = {"double": 1e-12, "float": 1e-5}  # [m] on x and y, [rad] on theta


def _compiler() -> str:
    cc = shutil.which(os.environ.get("CC", "gcc"))
    if cc is None:
        reason = "no C compiler (gcc) on this machine: the C controller is not compiled"
        if os.environ.get("CI"):  # as tests/browser/conftest.py: CI=true must not skip
            pytest.fail(reason + " (under CI=true, .ci/run installs Debian's gcc)")
        pytest.skip(reason + "; .ci/run installs Debian's gcc")
    return cc


def _config(n_wheels: int, mapping: str, derivative: str, latency: int = 0):
    return load_preset("robopersia-2005", [
        "plant.model=exact", "step.duration=3", "controller.position.limit=14",
        f"robot.wheel_angles_deg={LAYOUTS[n_wheels]}",
        f"controller.mapping={mapping}", f"controller.derivative={derivative}",
        f"plant.camera_latency={latency}", "plant.camera_noise_pos=0.002",
        "plant.camera_noise_heading=0.01", "plant.seed=7",
        "step.start=" + ",".join(map(str, START)),
        "step.target=" + ",".join(map(str, TARGET)),
    ])


def compile_step(cc: str, folder: Path, config, c_type: str) -> ctypes.CDLL:
    """Export ``config``'s C controller into ``folder``, compile it with CFLAGS into a
    shared library and load it."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in export_c_controller(config, "sil", c_type).items():
        (folder / name).write_text(text)
    lib = folder / "libomnituner_pd.so"
    subprocess.run([cc, *CFLAGS, "-shared", "-fPIC", str(folder / "omnituner_pd.c"),
                    "-o", str(lib), "-lm"], check=True, capture_output=True, text=True)
    return ctypes.CDLL(str(lib))


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    """``build(config, c_type)`` -> the loaded library; each variant compiled once."""
    cc = _compiler()
    folder = tmp_path_factory.mktemp("c_controller")
    cache: dict[tuple, ctypes.CDLL] = {}

    def make(config, c_type: str) -> ctypes.CDLL:
        c = config.controller
        key = (config.robot.wheel_angles_deg, c.mapping, c.derivative, c_type)
        if key not in cache:
            cache[key] = compile_step(cc, folder / f"v{len(cache)}", config, c_type)
        return cache[key]

    return make


class _Switching:
    """Set-point changes to SECOND_TARGET at sample SWITCH_AT (for either controller)."""

    k = 0

    def target(self) -> tuple[float, float, float]:
        return SECOND_TARGET if self.k >= SWITCH_AT else TARGET


class PythonStep(_Switching):
    def __init__(self, config) -> None:
        self.pd = PDController(config)

    def step(self, z):
        self.pd.target = self.target()
        self.k += 1
        return self.pd.step(z)


class CStep(_Switching):
    """The C step through ctypes. The Python controller takes the set-point before the
    run to be the start pose (on the error, its first difference sees the whole step);
    the C step's first call has no kick, so the first period begins with one call
    holding the start pose, the firmware's state when the step is commanded."""

    def __init__(self, lib: ctypes.CDLL, config, c_type: str) -> None:
        real = ctypes.c_double if c_type == "double" else ctypes.c_float

        class State(ctypes.Structure):  # struct omnituner_pd_state, as the header has it
            _fields_ = [("started", ctypes.c_int), ("prev", real * 3),
                        ("prev_pose", real * 3)]

        self.n = config.robot.n_wheels
        self.vec3, self.vecn = real * 3, real * self.n
        self.state = State()
        self.lib = lib
        lib.omnituner_pd_init(ctypes.byref(self.state))
        assert self.state.started == 0

    def _call(self, z, target) -> list[float]:
        u = self.vecn()
        self.lib.omnituner_pd_step(ctypes.byref(self.state), self.vec3(*z),
                                   self.vec3(*target), u)
        return list(u)

    def step(self, z):
        if self.k == 0:
            self._call(z, START)
        u = self._call(z, self.target())
        self.k += 1
        return u


CASES = [(n, mapping, derivative, latency)
         for n in (3, 4, 6)
         for mapping in ("projection", "decoupled", "compensated")
         for derivative in ("measurement", "error")
         for latency in (0, 2)]


@pytest.mark.parametrize("c_type", ["double", "float"])
@pytest.mark.parametrize("n, mapping, derivative, latency", CASES,
                         ids=[f"{n}w-{m}-{d}-lat{lat}" for n, m, d, lat in CASES])
def test_the_c_step_runs_the_python_trace(build, capfd, n, mapping, derivative, latency,
                                          c_type):
    config = _config(n, mapping, derivative, latency)
    python = simulate(config, controller=PythonStep(config))
    c_run = simulate(config, controller=CStep(build(config, c_type), config, c_type))
    assert "runtime error" not in capfd.readouterr().err  # UBSan found nothing
    gap = np.abs(c_run.pose - python.pose)
    assert gap.max() <= TOLERANCE[c_type], f"max gap {gap.max():.3g}"
    # the run is one that tests something: it reached the second set-point, its heading
    # went through +-pi (the wrap) twice, and the wheels met the u_max clip (the norm
    # limiter acts too: Kp |e| = 35 V at the start, over the 14 V limit)
    assert np.hypot(*(python.pose[-1, :2] - SECOND_TARGET[:2])) < 0.05
    wrapped = np.arctan2(np.sin(python.pose[:, 2]), np.cos(python.pose[:, 2]))
    assert np.count_nonzero(np.abs(np.diff(wrapped)) > math.pi) >= 2
    assert np.abs(python.u).max() == config.motor.u_max
    if c_type == "float":  # a float build really computes in float
        assert gap.max() > 1e-12


MISTAKES = {  # what a hand-written step gets wrong, as edits of the generated C
    "heading error not wrapped": ("et = wrap(target[2] - pose[2]);",
                                  "et = target[2] - pose[2];"),
    "limiter per axis": ("fx = fx * scale;\n    fy = fy * scale;",
                         "(void)scale;\n"
                         "    fx = clip(fx, -POSITION_LIMIT, POSITION_LIMIT);\n"
                         "    fy = clip(fy, -POSITION_LIMIT, POSITION_LIMIT);"),
    "body frame sign": ("fby = -sn * fx + c * fy;", "fby = sn * fx + c * fy;"),
    "no u_max clip": ("u[i] = clip(u[i], -U_MAX, U_MAX);",
                      "u[i] = clip(u[i], -2 * U_MAX, 2 * U_MAX);"),
}


@pytest.mark.parametrize("mistake", MISTAKES)
def test_the_loop_catches_a_hand_written_steps_mistakes(tmp_path, mistake):
    """The comparison above is not blind: each classic mistake moves the trace > 1 cm."""
    cc = _compiler()
    config = _config(3, "compensated", "error", 2)
    old, new = MISTAKES[mistake]
    compile_step(cc, tmp_path, config, "double")  # writes the files
    source = (tmp_path / "omnituner_pd.c").read_text()
    assert source.count(old) == 1
    (tmp_path / "omnituner_pd.c").write_text(source.replace(old, new))
    lib = tmp_path / "wrong.so"
    subprocess.run([cc, *CFLAGS, "-shared", "-fPIC", str(tmp_path / "omnituner_pd.c"),
                    "-o", str(lib), "-lm"], check=True, capture_output=True, text=True)
    python = simulate(config, controller=PythonStep(config))
    wrong = simulate(config, controller=CStep(ctypes.CDLL(str(lib)), config, "double"))
    assert np.abs(wrong.pose - python.pose).max() > 0.01


def test_undefined_behaviour_in_the_step_shows_in_the_check(tmp_path, capfd):
    """The UBSan check above sees a report: a shift by 40 bits planted in the step."""
    cc = _compiler()
    config = _config(3, "projection", "measurement")
    compile_step(cc, tmp_path, config, "double")
    source = (tmp_path / "omnituner_pd.c").read_text()
    planted = source.replace("        s->started = 1;\n    }",
                             "        s->started = 1;\n    }\n"
                             "    i = 1 << (s->started * 40);\n    (void)i;")
    assert planted != source
    (tmp_path / "omnituner_pd.c").write_text(planted)
    lib = tmp_path / "ub.so"
    subprocess.run([cc, *CFLAGS, "-shared", "-fPIC", str(tmp_path / "omnituner_pd.c"),
                    "-o", str(lib), "-lm"], check=True, capture_output=True, text=True)
    simulate(config, controller=CStep(ctypes.CDLL(str(lib)), config, "double"))
    assert "runtime error: shift exponent 40" in capfd.readouterr().err


def test_every_mapping_and_derivative_setting_gives_its_own_trace():
    """The cases above differ from one another: an equal trace is not a trivial one."""
    runs = [simulate(_config(3, m, d), controller=PythonStep(_config(3, m, d))).pose
            for m in ("projection", "decoupled", "compensated")
            for d in ("measurement", "error")]
    for i in range(len(runs)):
        for j in range(i):
            assert np.abs(runs[i] - runs[j]).max() > 1e-3


def test_the_generated_files_are_c99_with_the_issue_api(tmp_path):
    cc = _compiler()
    files = export_c_controller(_config(4, "compensated", "error"), "api", "float")
    header, source = files["omnituner_pd.h"], files["omnituner_pd.c"]
    assert "#define OMNITUNER_N_WHEELS 4" in header
    assert "typedef float omnituner_real;" in header
    assert "typedef struct omnituner_pd_state omnituner_pd_state;" in header
    assert "void omnituner_pd_init(omnituner_pd_state *s);" in header
    assert re.search(r"void omnituner_pd_step\(omnituner_pd_state \*s, const omnituner_real "
                     r"pose\[3\],\s+const omnituner_real target\[3\], omnituner_real "
                     r"u\[OMNITUNER_N_WHEELS\]\);", header)
    includes = re.findall(r"#include\s*(\S+)", header + source)
    assert sorted(includes) == ['"omnituner_pd.h"', "<math.h>"]
    assert not re.search(r"\b(malloc|calloc|realloc|free)\b", source)
    # no globals: every file-scope object is a static const
    assert not re.search(r"^(?!static const )(?:[a-z_]+ )+[A-Za-z_]+\s*(\[[^]]*\])*\s*=",
                         source, re.M)
    assert "atan2f(" in source and "hypotf(" in source
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    subprocess.run([cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-c",
                    str(tmp_path / "omnituner_pd.c"), "-o", str(tmp_path / "pd.o")],
                   check=True, capture_output=True, text=True)


def test_the_readme_firmware_loop_compiles_against_the_export(tmp_path, capsys):
    """README's C example, compiled as it stands against files the CLI wrote."""
    from app.cli import main

    cc = _compiler()
    assert main(["preset", "export", "robopersia-2005", "--format", "c-controller",
                 "-o", str(tmp_path)]) == 0
    readme = (ROOT / "README.md").read_text()
    example = re.search(r"```c\n(.*?)\n```", readme, re.S).group(1)
    assert "omnituner_pd_step(" in example
    (tmp_path / "loop.c").write_text(example + "\n")
    subprocess.run([cc, *CFLAGS, "-pedantic", "-c", str(tmp_path / "loop.c"),
                    "-I", str(tmp_path), "-o", str(tmp_path / "loop.o")],
                   check=True, capture_output=True, text=True)


def _cli(capsys, *argv: str) -> tuple[int, str, str]:
    from app.cli import main

    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_the_export_is_byte_identical_for_the_same_preset(tmp_path, capsys):
    """Twice, by name and from a copy of the preset's file elsewhere: the same bytes,
    and no path or date in them."""
    src = ROOT / "static" / "presets" / "robopersia-2005.json"
    copy = tmp_path / "elsewhere" / "deep" / "robopersia-2005.json"
    copy.parent.mkdir(parents=True)
    copy.write_bytes(src.read_bytes())
    outs = []
    for i, what in enumerate(("robopersia-2005", str(copy), "robopersia-2005")):
        out = tmp_path / f"out{i}"
        code, _, err = _cli(capsys, "preset", "export", what, "--format", "c-controller",
                            "-o", str(out))
        assert code == 0, err
        outs.append({f: (out / f).read_bytes() for f in C_CONTROLLER_FILES})
    assert outs[0] == outs[1] == outs[2]
    text = b"".join(outs[0].values()).decode()
    assert str(tmp_path) not in text and "elsewhere" not in text
    assert not re.search(r"20\d\d-\d\d-\d\d|\d\d:\d\d:\d\d", text)
    assert sorted(p.name for p in (tmp_path / "out0").iterdir()) == sorted(C_CONTROLLER_FILES)
    # --c-type float: other bytes, and its own type
    code, _, _ = _cli(capsys, "preset", "export", "robopersia-2005", "--format",
                      "c-controller", "--c-type", "float", "-o", str(tmp_path / "f"))
    assert code == 0
    assert "typedef float omnituner_real;" in (tmp_path / "f" / "omnituner_pd.h").read_text()


@pytest.mark.parametrize("path, value, needle", [
    (("robot", "wheel_angles_deg"), [0, 180, 0], "singular"),
    (("controller", "position", "kp"), -5, "controller.position.kp must be between"),
    (("motor", "u_max"), 400, "motor.u_max must be between"),
])
def test_a_bad_preset_is_refused_at_export(tmp_path, capsys, path, value, needle):
    import json

    doc = json.loads((ROOT / "static" / "presets" / "robopersia-2005.json").read_text())
    node = doc["config"]
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    out = tmp_path / "fw"
    code, stdout, err = _cli(capsys, "preset", "export", str(bad), "--format",
                             "c-controller", "-o", str(out))
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("omnituner: error:") and needle in err
    assert stdout == "" and not out.exists()  # nothing written


def test_the_output_must_be_a_folder(tmp_path, capsys):
    a_file = tmp_path / "taken"
    a_file.write_text("mine")
    code, _, err = _cli(capsys, "preset", "export", "robopersia-2005", "--format",
                        "c-controller", "-o", str(a_file))
    assert code == 2 and "is not a folder" in err and err.count("\n") == 1
    assert a_file.read_text() == "mine"


def test_c_type_needs_the_c_controller_format(capsys):
    code, _, err = _cli(capsys, "preset", "export", "robopersia-2005", "--format", "c",
                        "--c-type", "float")
    assert code == 2 and err == "omnituner: error: --c-type needs --format c-controller\n"


def test_no_compiler_skips_outside_ci_and_fails_under_it(monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-omnituner")
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no C compiler"):
        _compiler()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="under CI=true"):
        _compiler()


if __name__ == "__main__":  # the worst gaps over the matrix (docs/physics.md quotes them)
    import tempfile

    cc = shutil.which("gcc") or "gcc"
    with tempfile.TemporaryDirectory() as tmp:
        for c_type in ("double", "float"):
            worst = 0.0
            for i, case in enumerate(CASES):
                config = _config(*case)
                lib = compile_step(cc, Path(tmp) / f"{c_type}{i}", config, c_type)
                python = simulate(config, controller=PythonStep(config))
                c_run = simulate(config, controller=CStep(lib, config, c_type))
                worst = max(worst, float(np.abs(c_run.pose - python.pose).max()))
            print(f"{c_type}: worst |C - Python| over {len(CASES)} runs {worst:.2g}")
