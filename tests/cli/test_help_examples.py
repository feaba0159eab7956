"""Every example in a command's --help runs as written from the repo root (in-process, with the
repo-relative inputs made absolute and the outputs in a temporary folder)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import click
import pytest

from tmmkit.cli.main import cli, main

ROOT = Path(__file__).resolve().parents[2]
SLOW = ("tmmkit demo", "tmmkit fuse compare")
"""Examples that run the whole demo or several filters over the Berlin drive (covered by `make
demo` and the fusion tests): under the slow marker (`make test-slow`)."""


def _commands(group: click.Group, ctx: click.Context, path: tuple[str, ...] = ()):
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        yield (*path, name), cmd
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, ctx, (*path, name))


def help_examples() -> list[str]:
    ctx = click.Context(cli)
    found = [cli.epilog or ""] + [cmd.epilog or "" for _, cmd in _commands(cli, ctx)]
    out: list[str] = []
    for text in found:
        text = re.sub(r"\\\n\s*", " ", text)
        for line in text.splitlines():
            k = line.find("tmmkit ")
            if k >= 0:
                example = line[k:].split(" > ")[0].strip()
                if example not in out:
                    out.append(example)
    return out


EXAMPLES = help_examples()


def test_every_command_has_an_example():
    ctx = click.Context(cli)
    missing = [" ".join(p) for p, cmd in _commands(cli, ctx) if not (cmd.epilog or "").strip()]
    assert missing == []
    assert len(EXAMPLES) >= 12


@pytest.mark.parametrize(
    "example",
    [pytest.param(e, marks=pytest.mark.slow) if e.startswith(SLOW) else e for e in EXAMPLES],
)
def test_help_example_runs(example, tmp_path, monkeypatch, capsys):
    args = shlex.split(example)[1:]
    args = [str(ROOT / a) if "/" in a and (ROOT / a).exists() else a for a in args]
    monkeypatch.chdir(tmp_path)
    code = main(args)
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "internal error" not in err and "Traceback" not in out + err
