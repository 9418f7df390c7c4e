"""Results written through ``thermalsim.outputs`` get the permissions a plain ``open`` would
give: 0o666 less the umask for a new file, the old mode for a file replaced. (``mkstemp``,
which the crash-safe write uses, creates its file 0o600.)"""
from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from thermalsim import outputs


@pytest.fixture
def umask_027():
    old = os.umask(0o027)
    try:
        yield 0o027
    finally:
        os.umask(old)


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_a_new_file_gets_0666_less_the_umask(tmp_path: Path, umask_027: int) -> None:
    target = outputs.write_bytes(tmp_path / "results.csv", b"a,b\n1,2\n")
    assert _mode(Path(target)) == 0o640
    assert Path(target).read_bytes() == b"a,b\n1,2\n"


def test_a_writer_given_the_temporary_path_gets_the_same_mode(tmp_path: Path, umask_027: int) -> None:
    target = tmp_path / "plot.png"
    with outputs.atomic_path(target) as tmp:
        assert _mode(tmp) == 0o600              # mkstemp's: private while incomplete
        tmp.write_bytes(b"\x89PNG")
    assert _mode(target) == 0o640


def test_a_replaced_file_keeps_its_mode(tmp_path: Path, umask_027: int) -> None:
    target = tmp_path / "report.md"
    target.write_text("old\n")
    os.chmod(target, 0o604)
    outputs.write_bytes(target, b"new\n")
    assert _mode(target) == 0o604
    assert target.read_text() == "new\n"


def test_the_umask_is_read_without_being_changed(umask_027: int) -> None:
    assert outputs._umask() == 0o027
    assert outputs._umask() == 0o027            # reading it did not change it
