"""Hand-made weather files for the reader and interpolation tests (written into tmp_path)."""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import pytest

ECCC_HEADER = [
    '"Station Name","TESTVILLE"', '"Province","ONTARIO"', '"Latitude","43.46"', '"Longitude","-80.38"',
    '"Elevation","321.60"', '"Climate Identifier","0000000"', '"WMO Identifier","00000"', '"TC Identifier","TST"',
    '"All times are specified in Local Standard Time (LST). Add 1 hour to adjust for Daylight Saving Time '
    'where and when it is observed."',
    '', '"Legend"', '"E","Estimated"', '"M","Missing"', '"NA","Not Available"',
    '"","Partner data that is not subject to review by the National Climate Archives"', '',
]
ECCC_COLUMNS = ('"Date/Time","Year","Month","Day","Time","Data Quality","Temp (\u00b0C)","Temp Flag",'
                '"Dew Point Temp (\u00b0C)"')


def eccc_row(stamp: str, temp: str) -> str:
    y, m, rest = stamp.split("-")
    d, hm = rest.split(" ")
    return f'"{stamp}","{y}","{m}","{d}","{hm}","","{temp}","","0.0"'


@pytest.fixture
def write_eccc(tmp_path: Path) -> Callable[..., Path]:
    """write_eccc(rows, name=..., columns=...) -> path of a Latin-1 ECCC-format CSV.

    ``rows`` are (stamp "YYYY-MM-DD HH:MM", temperature text) pairs or raw line strings."""

    def write(rows: Sequence[tuple[str, str] | str], name: str = "eccc.csv", columns: str = ECCC_COLUMNS) -> Path:
        lines = list(ECCC_HEADER) + [columns]
        lines += [r if isinstance(r, str) else eccc_row(*r) for r in rows]
        p = tmp_path / name
        p.write_bytes(("\n".join(lines) + "\n").encode("latin-1"))
        return p

    return write


EPW_HEADER = [
    "LOCATION,Testville,ON,CAN,TEST,000000,43.46,-80.38,-5.0,321.6",
    "DESIGN CONDITIONS,0", "TYPICAL/EXTREME PERIODS,0", "GROUND TEMPERATURES,0",
    "HOLIDAYS/DAYLIGHT SAVINGS,No,0,0,0", "COMMENTS 1,hand-made test file", "COMMENTS 2,",
    "DATA PERIODS,1,1,Data,Sunday, 1/ 1,12/31",
]


def epw_row(year: int, month: int, day: int, hour: int, dry_bulb: str, n_fields: int = 35) -> str:
    fields = [str(year), str(month), str(day), str(hour), "0", "?9?9?9?9E0", dry_bulb]
    fields += ["0"] * (n_fields - len(fields))
    return ",".join(fields)


@pytest.fixture
def write_epw(tmp_path: Path) -> Callable[..., Path]:
    """write_epw(rows, name=...) -> path; rows are (year, month, day, hour, dry_bulb_text[, n_fields])
    tuples or raw line strings."""

    def write(rows: Sequence[tuple | str], name: str = "test.epw", header: Sequence[str] = EPW_HEADER) -> Path:
        p = tmp_path / name
        lines = [r if isinstance(r, str) else epw_row(*r) for r in rows]
        p.write_text("\n".join(list(header) + lines) + "\n", encoding="ascii")
        return p

    return write
