"""The command line itself: --version, --log-level anywhere, help for every argument, the cache
command, and a README that lists every controller."""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from thermalsim.cli import build_parser, main
from thermalsim.control.registry import SPECS

ROOT = Path(__file__).resolve().parents[1]


def test_version(capsys):
    from thermalsim import __version__

    with pytest.raises(SystemExit) as ei:
        main(["--version"])
    assert ei.value.code == 0 and capsys.readouterr().out.strip() == f"thermalsim {__version__}"
    assert __version__ and __version__[0].isdigit()


@pytest.mark.parametrize("argv", [["--log-level", "DEBUG", "cache", "path"], ["cache", "path", "--log-level", "DEBUG"],
                                  ["cache", "--log-level", "debug", "path"]])
def test_log_level_before_or_after_the_command(argv):
    args = build_parser().parse_args(argv)
    assert args.log_level == "DEBUG" and args.command == "cache"


def test_log_level_defaults_to_warning():
    assert build_parser().parse_args(["cache"]).log_level == "WARNING"


def _subparsers(p: argparse.ArgumentParser):
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            yield from a.choices.items()


def test_every_argument_of_every_command_has_help():
    parser = build_parser()
    missing = [f"thermalsim {' '.join(a.option_strings) or a.dest}" for a in parser._actions
               if not a.help and not isinstance(a, argparse._SubParsersAction)]
    commands = dict(_subparsers(parser))
    assert {"run", "replay", "export-json", "validate", "cache", "calibrate", "sweep", "claims"} <= set(commands)
    for name, sub in commands.items():
        for a in sub._actions:
            if a.help is None or a.help == "":
                missing.append(f"thermalsim {name} {'/'.join(a.option_strings) or a.dest}")
    assert missing == []


def test_cache_info_and_clear(tmp_path, monkeypatch, capsys):
    from thermalsim.occupancy.error_matrix import cached_hamming_matrix

    monkeypatch.setenv("THERMALSIM_CACHE_DIR", str(tmp_path / "cache"))
    assert main(["cache"]) == 0
    assert "nothing cached yet" in capsys.readouterr().out
    bits = (np.random.default_rng(0).random((20, 2880)) < 0.3).astype(np.uint8)
    cached_hamming_matrix(bits, tmp_path / "cache")
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    size = sum(p.stat().st_size for p in (tmp_path / "cache").rglob("*") if p.is_file())
    assert str(tmp_path / "cache") in out and "2 file(s)" in out and f"({size} bytes)" in out and "hamming-" in out
    assert main(["cache", "clear"]) == 0
    assert "removed 2 file(s)" in capsys.readouterr().out
    assert not any(p.is_file() for p in (tmp_path / "cache").rglob("*"))
    assert main(["cache", "path"]) == 0 and capsys.readouterr().out.strip() == str(tmp_path / "cache")


def test_cache_folder_follows_xdg(monkeypatch, tmp_path):
    from thermalsim.cache import cache_dir

    monkeypatch.delenv("THERMALSIM_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == tmp_path / "thermalsim"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_dir() == Path.home() / ".cache" / "thermalsim"


def test_readme_lists_every_controller_and_explains_the_summer_schedule():
    readme = (ROOT / "README.md").read_text()
    for name in SPECS:
        assert f"`{name}`" in readme, name
    assert "near 18 °C" in readme and "23–25 °C" in readme and "summer-day" in readme


def test_help_runs_as_a_subprocess():
    proc = subprocess.run([sys.executable, "-m", "thermalsim", "validate", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "--log-level" in proc.stdout and "scenario TOML" in proc.stdout
