"""Recordings pinned byte for byte: a change made for speed must not change a single message.

Each case runs a short bundled scenario in-process and hashes every recorded message (topic,
log time, sequence, payload bytes, in file order) and the run metadata except the software
versions (which move with the environment, not with the simulation). The digests were taken
on the runtime before the per-tick CPU work of issue 11 (git 20a3e93); the in-process and the
multi-process modes are held equal to each other by tests/test_multiprocess.py, so these pin
both. A digest change means the simulation's output changed: if that is intended (a physics
or protocol change), regenerate with ``python tests/test_recording_golden.py`` and say why in
the commit.
"""
from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import pytest

from thermalsim.recording.reader import read_recording
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario

CASES = {
    # name: (season, hours, controller, spot, error_pct, pattern)
    "winter-schedule-spot": ("winter", 6.0, "schedule", True, 0.0, 0),
    "summer-reactive-spot": ("summer", 6.0, "reactive", True, 0.0, 0),
    "winter-reactive-nospot": ("winter", 24.0, "reactive", False, 20.0, 3),
}

GOLDEN = {
    "summer-reactive-spot": "2226bd0280e1f903ff7a9f80542dcce2bce1be64b5715bf2358950e26ca581f5",
    "winter-reactive-nospot": "2720b9df76bf98ce720358a5135448417b3753bf12378093a751e04ab6d1006e",
    "winter-schedule-spot": "9377f283cb5aed2b92e788ffcdba4fc744441bd4bba9a2d8732cc0694a17a7a0",
}


def recording_digest(path: Path) -> str:
    """sha256 of a recording's messages and run metadata (software versions left out)."""
    messages, meta, finished = read_recording(path)
    assert finished
    h = hashlib.sha256()
    for m in messages:
        h.update(f"{m.topic}\0{m.log_time_ns}\0{m.sequence}\0{len(m.data)}\0".encode())
        h.update(m.data)
    meta = {name: {k: v for k, v in md.items() if k != "versions"} for name, md in meta.items()}
    h.update(json.dumps(meta, sort_keys=True).encode())
    return h.hexdigest()


def run_case(make_scenario, out_dir: Path, name: str) -> str:
    season, hours, controller, spot, error, pattern = CASES[name]
    path = make_scenario(name, season=season, hours=hours, controller=controller, spot=spot, error=error,
                         pattern=pattern)
    return recording_digest(run_inprocess(load_scenario(path), out_dir / name / "run.mcap", progress=False))


@pytest.mark.parametrize("name", sorted(CASES))
def test_recording_bytes_are_unchanged(make_scenario, tmp_path, name: str) -> None:
    assert run_case(make_scenario, tmp_path, name) == GOLDEN[name]


if __name__ == "__main__":       # regenerate the digests (prints the GOLDEN table)
    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import TEMPLATE

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)

        def make(name: str, **kw) -> Path:
            season = kw["season"]
            text = TEMPLATE.format(name=name, date="2016-01-15" if season == "winter" else "2016-07-15",
                                   hours=kw["hours"], seed=7, season=season,
                                   weather="kitchener-waterloo-2016-01" if season == "winter" else "chicago-ohare-tmy3",
                                   error=kw["error"], pattern=kw["pattern"], controller=kw["controller"],
                                   spot=str(kw["spot"]).lower())
            p = root / f"{name}.toml"
            p.write_text(text)
            return p

        for case in sorted(CASES):
            print(f'    "{case}": "{run_case(make, root, case)}",')
