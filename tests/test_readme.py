"""Every command of the README's "Command line, in one minute" runs as written from the repo root
(in-process through tmmkit.cli.main, outputs in a temporary folder)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from tmmkit.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Command line, in one minute", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```sh\n(.*?)```", section, re.S).group(1)
    joined = re.sub(r"\\\n\s*", " ", block)
    return [line.split("#", 1)[0].strip() for line in joined.splitlines() if line.strip()]


COMMANDS = readme_commands()


def test_the_readme_lists_commands():
    assert len(COMMANDS) >= 7 and all(c.startswith(".venv/bin/tmmkit ") for c in COMMANDS)


@pytest.mark.parametrize("command", COMMANDS, ids=[" ".join(c.split()[1:3]) for c in COMMANDS])
def test_readme_command_runs(command, tmp_path, monkeypatch, capsys):
    args = shlex.split(command)[1:]
    # inputs are repo-relative: make them absolute, so that outputs land in tmp_path
    args = [str(ROOT / a) if (ROOT / a).exists() and "/" in a else a for a in args]
    monkeypatch.chdir(tmp_path)
    code = main(args)
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "Traceback" not in out + err and "internal error" not in err
