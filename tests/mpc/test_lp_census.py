"""The LP census of the benchmark harness (benchmarks/mpc_harness/lp_census.py, docs/mpc.md §5.7): every
LP of a decision gets its kind from the solver's trace, and the counts per kind add up to the solve's."""
from __future__ import annotations

from mpc_harness import load_instance
from collections import Counter

from mpc_harness.lp_census import _label, census, soc_outcome


def test_each_lp_of_a_trace_gets_its_kind() -> None:
    trace = [(0, "polish", 5, 0.0, "ok"), (1, "tr", 9, 0.0, "ok"), ("pred", 2.0, 1e-3, 0.125),
             (2, "polish", 4, 0.0, "ok"), ("soc", 0.05, 0.5, 0.125), ("ratio", 0.5, 0.1, 0.125),   # a correction
             (3, "tr", 3, 0.0, "ok"), ("pred", 1.0, 1e-3, 0.125), ("ratio", -2.0, 0.1, 0.125),
             (4, "tr-bounds", 1, 0.0, "ok"), ("pred", 0.5, 1e-3, 0.03), ("ratio", 0.9, 0.03, 0.03),
             (5, "tr", 0, 0.0, "ok"), ("pred", 1e-4, 1e-3, 0.06), (6, "polish", 0, 0.0, "ok")]
    assert _label(trace) == ["polish-start", "tr-first", "soc", "tr-later", "tr-bounds", "tr-later", "polish-final"]


def test_the_census_of_two_decisions_counts_every_lp_and_iteration() -> None:
    """Two SA winter decisions in sequence (the second from the first's bases): the kinds' LPs and
    iterations add up to the solver's totals (checked inside ``census``), and the basis changes are
    counted per column block for the LPs started from a known basis."""
    pb, _ = load_instance("winter-sa-0900-morning")
    pb.occupant_heat_comfort = "robust"
    per_kind, moves, n = census([pb, pb], [], blocks=True)
    assert n == 2
    # the second decision starts from the first's (repaired) bases in winter: no start polish (start_polish "auto")
    assert per_kind["polish-start"][0] == 1 and per_kind["tr-first"][0] == 2
    assert sum(v[1] for v in per_kind.values()) > 0
    assert "S" in moves["tr-first"] and "rows" in moves["tr-first"]


def test_a_second_order_correction_is_classified_by_its_ratios() -> None:
    assert soc_outcome(-2.0, 0.4, 0.1) == "rejection turned into an acceptance"
    assert soc_outcome(0.3, 0.6, 0.1) == "better accepted point"
    assert soc_outcome(-3.0, -1.0, 0.1) == "improved, step rejected anyway"
    assert soc_outcome(-1.0, -1.0, 0.1) == "no improvement, step rejected"
    assert soc_outcome(0.5, 0.5, 0.1) == "no improvement, step accepted"


def test_the_census_counts_the_second_order_corrections_of_the_trace() -> None:
    pb, _ = load_instance("winter-sa-0900-morning")
    outcomes: Counter = Counter()
    per_kind, _, _ = census([pb, pb], [], blocks=False, soc=outcomes)
    assert sum(outcomes.values()) == per_kind.get("soc", [0])[0]      # one outcome per correction LP
