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
    assert argv[0] == ".venv/bin/omnituner"  # as the install leaves it (issue 24)
    monkeypatch.chdir(ROOT)
    assert main(argv[1:]) == 0
    assert capsys.readouterr().out.rstrip("\n") == blocks[0]
    # the second block is the same log asked for alpha, m and J together
    assert main(argv[1:] + ["--fit", "motor.alpha,robot.mass,robot.inertia,"
                            "plant.camera_latency"]) == 0
    assert capsys.readouterr().out.rstrip("\n") == blocks[1]


def test_the_slipping_example_shows_the_commands_own_output(capsys, monkeypatch):
    """The third block: the slipping log fitted on the traction plant; and the text's
    figure for the same log fitted without traction."""
    section = _section()
    commands = re.findall(r"```sh\n(.*?)\n```", section, re.S)
    blocks = re.findall(r"```text\n(.*?)\n```", section, re.S)
    argv = shlex.split(commands[1].strip())
    assert argv[:2] == [".venv/bin/omnituner", "identify"] and "plant.traction=on" in argv
    monkeypatch.chdir(ROOT)
    assert main(argv[1:]) == 0
    assert capsys.readouterr().out.rstrip("\n") == blocks[2]
    assert main(["identify", argv[2], "--slip", "off"]) == 0
    blind = capsys.readouterr().out
    x_mm = float(re.search(r"rms, voltages replayed: +x [\d.]+ -> ([\d.]+) mm", blind).group(1))
    assert f"without traction, the same log leaves {round(x_mm)} mm of rms error on x" in \
        " ".join(section.split())
    assert "warning: the residuals" in blind and "plant.traction=on" in blind
