"""A process reuses a pool only for a scenario with the same pool inputs and the same bytes."""
from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from thermalsim.occupancy.setup import PoolMemo, pool_key, scenario_assignment, scenario_pool
from thermalsim.scenario import scenario_from_text

EXAMPLES = Path(str(resources.files("thermalsim") / "data" / "examples" / "own-occupancy"))
BASE = """
[run]
name = "memo"
start_date = 2016-01-15
season = "winter"
seed = 3
[weather]
source = "kitchener-waterloo-2016-01"
[controller]
kind = "schedule"
[occupancy]
source = "{source}"
pool_generated = 400
"""


def scenario(source: Path | str, extra: str = ""):
    return scenario_from_text(BASE.format(source=source) + extra, Path(source).parent / "t.toml")


def test_same_inputs_reuse_the_pool_and_assignment_fields_do_not_matter(tmp_path: Path) -> None:
    csv = tmp_path / "presence.csv"
    shutil.copy(EXAMPLES / "synthetic-presence-5min.csv", csv)
    memo = PoolMemo()
    first = scenario_pool(scenario(csv), memo=memo)
    again = scenario_pool(scenario(csv, "error_pct = 10\npattern = 4\ntolerance_pct = 2\n"), memo=memo)
    assert again is first and (memo.hits, memo.misses) == (1, 1)
    other_seed = scenario_pool(scenario(csv, "pool_seed = 5\n"), memo=memo)
    assert other_seed is not first and memo.misses == 2


def test_a_changed_file_is_a_new_pool(tmp_path: Path) -> None:
    csv = tmp_path / "presence.csv"
    shutil.copy(EXAMPLES / "synthetic-presence-5min.csv", csv)
    memo = PoolMemo()
    before = scenario_pool(scenario(csv), memo=memo)
    key = pool_key(scenario(csv))
    lines = csv.read_text().splitlines(keepends=True)
    csv.write_text("".join(lines[:len(lines) // 2]))           # the same path, other bytes
    assert pool_key(scenario(csv)) != key
    after = scenario_pool(scenario(csv), memo=memo)
    assert after is not before and memo.misses == 2
    assert after.pool.bits.shape != before.pool.bits.shape


def test_a_reused_pool_gives_what_a_fresh_one_gives() -> None:
    memo = PoolMemo(max_entries=1)
    sc = scenario_from_text(BASE.replace('source = "{source}"\n', 'source = "bundled"\n')
                            + "error_pct = 20\npattern = 2\n", "<memo>")
    fresh = scenario_pool(sc)
    memo_pool = scenario_pool(sc, memo=memo)
    reused = scenario_pool(sc, memo=memo)
    assert reused is memo_pool and memo.hits == 1
    assert np.array_equal(fresh.pool.bits, reused.pool.bits)
    assert np.array_equal(fresh.pool.distances, reused.pool.distances)
    a, b = scenario_assignment(sc, fresh), scenario_assignment(sc, reused)
    assert a.picks == b.picks
    with pytest.raises(ValueError):                 # read-only: no run can change it for the next
        reused.actual_indices[0] = 0
