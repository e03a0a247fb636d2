"""README's worked example of ``omnituner identify`` prints what the command prints."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from app.cli import main

ROOT = Path(__file__).resolve().parent.parent


def _section() -> str:
    text = (ROOT / "README.md").read_text()
    return text.split("## Fit the model to your robot", 1)[1].split("\n## ", 1)[0]


def test_the_worked_example_shows_the_commands_own_output(capsys, monkeypatch):
    section = _section()
    command = re.search(r"```sh\n(.*?)\n```", section, re.S).group(1).strip()
    blocks = re.findall(r"```text\n(.*?)\n```", section, re.S)
    argv = shlex.split(command)
    assert argv[0] == "omnituner"
    monkeypatch.chdir(ROOT)
    assert main(argv[1:]) == 0
    assert capsys.readouterr().out.rstrip("\n") == blocks[0]
    # the second block is the same log asked for alpha, m and J together
    assert main(argv[1:] + ["--fit", "motor.alpha,robot.mass,robot.inertia,"
                            "plant.camera_latency"]) == 0
    assert capsys.readouterr().out.rstrip("\n") == blocks[1]
