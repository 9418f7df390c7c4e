"""A full disk (issue 10): one clear message naming the path, exit code OUTPUT_ERROR (4), and
no complete-looking partial output - no kpis.json beside a truncated timeseries.csv, no
``<run>.mcap`` when the recording could not be finished.

The disk is a real one: a size-limited tmpfs mounted for the test (root may mount, as in CI's
container). Where mounting is not allowed, the same commands run under a per-file size limit
(RLIMIT_FSIZE): the kernel then refuses the write that crosses it (EFBIG, "file size limit
reached") exactly where ENOSPC would come - a real failed write at the same boundary, not a
simulated one. The test says which it used.
"""
from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
from pathlib import Path
from typing import Callable, Iterator

import pytest

from thermalsim.exitcodes import ExitCode
from thermalsim.recording.reader import load_run
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario


class TinyDisk:
    """A folder on a small file system (``mode`` "tmpfs"), or - where mounting is not allowed -
    an ordinary folder whose writers run under RLIMIT_FSIZE = ``size_bytes`` (``mode`` "rlimit")."""

    def __init__(self, path: Path, size_bytes: int):
        self.path, self.size_bytes = path, size_bytes
        path.mkdir(parents=True)
        # TINY_DISK=rlimit: exercise the fallback on a machine that could mount
        ok = os.environ.get("TINY_DISK") != "rlimit" and os.geteuid() == 0 and subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size_bytes}", "tmpfs", str(path)],
            capture_output=True).returncode == 0
        self.mode = "tmpfs" if ok else "rlimit"

    def preexec(self) -> Callable[[], None] | None:
        if self.mode == "tmpfs":
            return None
        size = self.size_bytes

        def limit() -> None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)     # the write fails (EFBIG) instead of a kill
            resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
        return limit

    def close(self) -> None:
        if self.mode == "tmpfs":
            subprocess.run(["umount", "-l", str(self.path)], capture_output=True)


@pytest.fixture
def tiny_disk(tmp_path: Path) -> Iterator[Callable[[int], TinyDisk]]:
    made: list[TinyDisk] = []

    def make(size_bytes: int) -> TinyDisk:
        d = TinyDisk(tmp_path / f"tiny{len(made)}", size_bytes)
        made.append(d)
        print(f"full-disk test on a {d.mode} of {size_bytes} bytes at {d.path}")
        return d
    yield make
    for d in made:
        d.close()


def _cli(disk: TinyDisk, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "thermalsim", *args], capture_output=True, text=True, timeout=300,
                          preexec_fn=disk.preexec())


def _one_clear_message(stderr: str, path_part: str) -> str:
    assert "Traceback" not in stderr, stderr[-3000:]
    lines = [ln for ln in stderr.splitlines() if "no space left on the device" in ln or "file size limit" in ln]
    assert lines, stderr[-3000:]
    assert any(path_part in ln for ln in lines), lines
    print(f"the message: {lines[0]}")
    return lines[0]


@pytest.fixture
def recording(make_scenario: Callable[..., Path], tmp_path: Path) -> Path:
    path = make_scenario("full", hours=8.0)
    return run_inprocess(load_scenario(path), tmp_path / "full.mcap", progress=False)


def test_a_report_on_a_full_disk_names_the_file_and_leaves_no_complete_looking_result(
        recording: Path, tiny_disk: Callable[[int], TinyDisk]) -> None:
    disk = tiny_disk(64 * 1024)                   # the 8-h time series is ~4x that
    out = disk.path / "report"
    out.mkdir()
    (out / "kpis.json").write_text('{"from": "an earlier report"}')      # must not survive as if current
    res = _cli(disk, "replay", str(recording), "--out", str(out))
    assert res.returncode == int(ExitCode.OUTPUT_ERROR), (res.returncode, res.stderr[-3000:])
    _one_clear_message(res.stderr, str(out / "timeseries.csv"))
    left = sorted(p.name for p in out.iterdir())
    assert "kpis.json" not in left and "timeseries.csv" not in left, left
    assert not [n for n in left if ".tmp" in n], f"temporary files left behind: {left}"


def test_a_run_whose_recording_fills_the_disk_exits_4_and_leaves_no_complete_recording(
        make_scenario: Callable[..., Path], tiny_disk: Callable[[int], TinyDisk]) -> None:
    disk = tiny_disk(256 * 1024)                  # the 8-h recording is ~400 kB
    path = make_scenario("fill", hours=8.0)
    sc = load_scenario(path)
    out = disk.path / "runs"
    res = _cli(disk, "run", str(path), "--out", str(out), "--no-progress")
    assert res.returncode == int(ExitCode.OUTPUT_ERROR), (res.returncode, res.stderr[-3000:])
    _one_clear_message(res.stderr, f"{sc.run_id}.mcap")
    verdict = [ln for ln in res.stderr.splitlines() if ln.startswith("run failed:")]
    assert len(verdict) == 1 and f"logger: cannot write {out / sc.run_id}.mcap" in verdict[0], verdict
    assert "no space left" in verdict[0] or "file size limit" in verdict[0], verdict
    assert not (out / f"{sc.run_id}.mcap").exists(), "a recording that could not be finished looks complete"
    assert not (out / f"{sc.run_id}.secrets").exists()
    partial = out / f"{sc.run_id}.mcap.partial"
    if partial.exists():                           # what reached the disk is still readable
        assert not load_run(partial).complete


def test_an_in_process_run_on_a_full_disk_exits_4_with_one_message(
        make_scenario: Callable[..., Path], tiny_disk: Callable[[int], TinyDisk]) -> None:
    disk = tiny_disk(256 * 1024)
    path = make_scenario("fillin", hours=8.0)
    sc = load_scenario(path)
    out = disk.path / "runs"
    res = _cli(disk, "run", str(path), "--in-process", "--out", str(out), "--no-progress")
    assert res.returncode == int(ExitCode.OUTPUT_ERROR), (res.returncode, res.stderr[-3000:])
    _one_clear_message(res.stderr, f"{out / sc.run_id}.mcap")
    assert [ln for ln in res.stderr.splitlines() if ln.startswith("error: cannot write")], res.stderr[-2000:]
    assert not (out / f"{sc.run_id}.mcap").exists()
