"""Start-up of the command line: the entry point imports only click, sub-commands load on use,
``tmmkit --help`` lists each with its own short help; the compile note on a cold cache only."""

import importlib
import json
import os
import subprocess
import sys

import click

import tmmkit
from tmmkit.cli.main import COMMANDS, cli, main

HEAVY = ("numpy", "numba", "scipy", "sklearn", "pandas", "tmmkit.robust", "tmmkit.filters",
         "tmmkit.motion", "tmmkit.fusion", "tmmkit.photo", "tmmkit.cli.fuse")


def loaded_after(code: str) -> list[str]:
    """The HEAVY modules in sys.modules after running ``code`` in a fresh interpreter."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    mods = json.loads(out.stdout.strip().splitlines()[-1])
    return [m for m in HEAVY if m in mods]


def test_entry_point_imports_no_numerical_code():
    assert loaded_after("import tmmkit.cli.main") == []


def test_version_and_help_import_no_numerical_code():
    run = "from tmmkit.cli.main import main\nmain(['{}'])"
    assert loaded_after(run.format("--version")) == []
    assert loaded_after(run.format("--help")) == []


def test_robust_does_not_import_sklearn():
    assert "sklearn" not in loaded_after("import tmmkit.robust")
    assert "sklearn" not in loaded_after("import tmmkit.photo.cleaning")


def test_photo_relor_imports_no_numba_or_scipy_stats():
    """A plain ``photo relor`` (scripts call it per pair) needs numpy and scipy.linalg only: the
    robust engines import numba, scipy.stats, scipy.special and scipy.optimize when used."""
    mods = loaded_after("import tmmkit.cli.photo, tmmkit.photo.cleaning")
    assert "numba" not in mods
    probe = ("import tmmkit.cli.photo, tmmkit.photo.cleaning, sys\n"
             "print(sorted(m for m in sys.modules if m.startswith(('scipy.stats', "
             "'scipy.optimize', 'scipy.special'))))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_short_help_of_every_command_is_its_own():
    """COMMANDS' short helps (shown by --help without loading) are the commands' docstrings."""
    ctx = click.Context(cli)
    for name, (module, attr, short) in COMMANDS.items():
        cmd = getattr(importlib.import_module(module), attr)
        assert cmd.help.split("\n\n")[0].strip() == short, name
        assert cli.get_command(ctx, name) is cmd
    assert sorted(cli.list_commands(ctx)) == sorted(COMMANDS)


def test_help_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert f"\n  {name} " in out


def test_version_is_the_package_version(capsys):
    from importlib.metadata import version

    assert tmmkit.__version__ == version("tmmkit")
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"tmmkit, version {tmmkit.__version__}"


def test_compile_note_once_and_only_on_a_cold_cache(tmp_path):
    """A process that compiles prints the note once on stderr; a warm cache prints nothing."""
    code = (
        "from tmmkit import _jit\n_jit.announce_compilation()\n"
        "from tmmkit._jit import jit\n"
        "@jit\ndef add(a, b):\n    return a + b\n"
        "@jit\ndef mul(a, b):\n    return a * b\n"
        "assert add(1.0, 2.0) == 3.0 and mul(2.0, 3.0) == 6.0\n"
    )
    src = tmp_path / "kern.py"
    src.write_text(code)
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}

    def stderr() -> str:
        return subprocess.run([sys.executable, str(src)], capture_output=True, text=True,
                              env=env, check=True).stderr

    cold = stderr()
    assert cold.count("compiling tmmkit's numba kernels") == 1, cold
    assert stderr() == ""


def test_kernels_cached_in_the_user_cache_folder(tmp_path):
    """Without NUMBA_CACHE_DIR the compiled kernels go to $XDG_CACHE_HOME/tmmkit/numba."""
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return
    src = tmp_path / "kern2.py"
    src.write_text("from tmmkit._jit import jit\n@jit\ndef add(a, b):\n    return a + b\n"
                   "assert add(1, 2) == 3\n")
    env = {"XDG_CACHE_HOME": str(tmp_path / "xdg"), "HOME": str(tmp_path), "PATH": "/usr/bin"}
    subprocess.run([sys.executable, str(src)], env=env, check=True)
    cached = list((tmp_path / "xdg" / "tmmkit" / "numba").rglob("kern2.add-*.nbi"))
    assert len(cached) == 1


def test_cache_folder_named_by_the_kernel_sources():
    """numba checks only a kernel's own file: the cache folder is named by a hash of every
    kernel module, so that the run loops (filters/compiled.py) never load machine code built
    against an older filters/kernels.py."""
    from tmmkit import _jit

    mods = _jit.kernel_modules()
    for rel in ("filters/compiled.py", "filters/kernels.py", "motion/kernels.py"):
        assert rel in mods
    assert "cli/main.py" not in mods and "robust/lxs.py" not in mods
    fp = _jit.source_fingerprint()
    assert len(fp) == 12 and int(fp, 16) >= 0
    from tmmkit.filters.kernels import copy1

    assert f"{os.sep}{fp}{os.sep}" in copy1._cache._cache_path
