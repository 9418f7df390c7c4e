"""docs/kpis.md quotes the KPI registry's own table: a KPI added, removed or re-described in
`RUN_KPIS` without the page following it fails here (the page is the KPIs' contract)."""
from __future__ import annotations

import re
from pathlib import Path

from thermalsim.metrics import registry

DOC = Path(__file__).resolve().parents[2] / "docs" / "kpis.md"
BLOCK = re.compile(r"<!-- kpi-table: generated[^\n]*-->\n(.*?)<!-- kpi-table: end -->\n", re.S)


def test_the_kpi_page_quotes_the_registry_table_as_it_is() -> None:
    found = BLOCK.findall(DOC.read_text(encoding="utf-8"))
    assert len(found) == 1, "docs/kpis.md must hold exactly one generated KPI table"
    assert found[0] == registry.kpi_table_markdown()
    keys = re.findall(r"^\| `([^`]+)` \|", found[0], re.M)
    assert keys == [spec.key for spec in registry.RUN_KPIS]


def test_a_pipe_in_a_description_does_not_split_its_cell() -> None:
    for line in registry.kpi_table_markdown().splitlines():
        assert len(re.findall(r"(?<!\\)\|", line)) == 6, line
