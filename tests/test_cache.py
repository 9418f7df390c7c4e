"""thermalsim.cache.ProcessMemo: the in-process memo behind the weather and occupancy-pool reuse."""
from __future__ import annotations

import pytest


def test_process_memo_reuses_by_key_drops_the_least_recently_used_and_keeps_no_failure():
    from thermalsim.cache import ProcessMemo

    memo: ProcessMemo[tuple[int]] = ProcessMemo(max_entries=2)
    built: list[str] = []

    def build(name: str) -> tuple[int]:
        built.append(name)
        return (len(built),)

    a = memo.get_or_build("a", lambda: build("a"))
    assert memo.get_or_build("a", lambda: build("a")) is a and built == ["a"] and (memo.hits, memo.misses) == (1, 1)
    memo.get_or_build("b", lambda: build("b"))
    memo.get_or_build("a", lambda: build("a"))          # "a" is now the most recently used
    memo.get_or_build("c", lambda: build("c"))          # so "b" is dropped
    assert len(memo) == 2 and built == ["a", "b", "c"]
    assert memo.get_or_build("a", lambda: build("a")) is a
    memo.get_or_build("b", lambda: build("b"))
    assert built == ["a", "b", "c", "b"]

    def bad() -> tuple[int]:
        raise ValueError("bad input")

    for _ in range(2):                                  # a failed build is not kept: it raises again
        with pytest.raises(ValueError, match="bad input"):
            memo.get_or_build("bad", bad)
    assert "bad" not in memo._values and memo.misses == 6
    memo.clear()
    assert len(memo) == 0
    with pytest.raises(ValueError, match="max_entries"):
        ProcessMemo(max_entries=0)
