"""Timestamps of users' data files, and the building's time zone.

One parser for every CSV a user brings (occupancy, calibration), so that the same text means
the same instant everywhere:

* ``YYYY-MM-DD HH:MM[:SS[.ffffff]]`` with ``T`` or a space between date and time, ``-`` or
  ``/`` between the date parts, and hours, days and months **with or without zero padding**
  (``2019-04-24 0:00`` is 00:00);
* an optional UTC offset: ``Z``, ``+01:00``, ``+0100``, ``+01`` (``UTC`` / ``GMT`` also
  accepted as a suffix).

A timestamp with an offset is an instant; it is **converted** to the building's local time
(:func:`parse_timezone`: an IANA name such as ``"Europe/Brussels"``, or a fixed offset such
as ``"+01:00"`` for local standard time), never dropped. A timestamp without an offset is
local wall-clock time already. Offsets without a building time zone are refused: dropping
them would shift every reading by the offset difference without a word.
"""
from __future__ import annotations

import datetime as dt
import re
import zoneinfo

__all__ = ["TimestampError", "parse_timezone", "parse_timestamp", "to_local", "format_period"]

_STAMP = re.compile(
    r"^\s*(\d{4})[-/](\d{1,2})[-/](\d{1,2})(?:[T ]+(\d{1,2}):(\d{1,2})(?::(\d{1,2})(?:[.,](\d{1,9}))?)?)?"
    r"\s*(Z|z|UTC|GMT|(?:UTC|GMT)?[+-]\d{1,2}(?::?\d{2})?)?\s*$"
)
_OFFSET = re.compile(r"^(?:UTC|GMT)?\s*([+-])(\d{1,2})(?::?(\d{2}))?$", re.IGNORECASE)


class TimestampError(ValueError):
    """A timestamp or time-zone text cannot be understood; the message says what was expected."""


def _offset(text: str) -> dt.timezone | None:
    if text.upper() in ("Z", "UTC", "GMT"):
        return dt.timezone.utc
    m = _OFFSET.match(text)
    if m is None:
        return None
    sign = -1 if m.group(1) == "-" else 1
    hours, minutes = int(m.group(2)), int(m.group(3) or 0)
    if hours > 14 or minutes >= 60:
        raise TimestampError(f"UTC offset {text!r} is out of range (-14:00 .. +14:00)")
    return dt.timezone(sign * dt.timedelta(hours=hours, minutes=minutes))


def parse_timezone(text: str) -> dt.tzinfo:
    """The building's time zone from an IANA name (``"Europe/Brussels"``) or a fixed offset.

    A fixed offset (``"+01:00"``, ``"UTC-05:00"``, ``"Z"``) means local *standard* time all
    year (no daylight saving), as in ECCC weather files. An IANA zone follows daylight
    saving: local wall-clock time then repeats an hour on the fall-back day.
    """
    s = str(text).strip()
    if not s:
        raise TimestampError("empty time zone; give an IANA name (e.g. 'Europe/Brussels') or an offset ('+01:00')")
    fixed = _offset(s)
    if fixed is not None:
        return fixed
    try:
        return zoneinfo.ZoneInfo(s)
    except (zoneinfo.ZoneInfoNotFoundError, ValueError):
        raise TimestampError(
            f"unknown time zone {s!r}; give an IANA name (e.g. 'Europe/Brussels', 'America/Toronto') "
            "or a fixed UTC offset (e.g. '+01:00')") from None


def parse_timestamp(text: str) -> dt.datetime:
    """Parse one timestamp (formats in the module docstring); aware if it carries an offset."""
    m = _STAMP.match(text)
    if m is None:
        raise TimestampError(
            f"unparsable timestamp {text!r} (expected YYYY-MM-DD HH:MM[:SS], optionally with a UTC offset "
            "such as +01:00 or Z)")
    year, month, day, hour, minute, second, frac, off = m.groups()
    micro = int((frac or "0")[:6].ljust(6, "0"))
    try:
        stamp = dt.datetime(int(year), int(month), int(day), int(hour or 0), int(minute or 0),
                            int(second or 0), micro)
    except ValueError as exc:
        raise TimestampError(f"timestamp {text!r}: {exc}") from None
    if off:
        tz = _offset(off)
        if tz is None:  # pragma: no cover - the pattern only lets through parsable offsets
            raise TimestampError(f"timestamp {text!r}: unparsable UTC offset {off!r}")
        stamp = stamp.replace(tzinfo=tz)
    return stamp


def to_local(stamp: dt.datetime, zone: dt.tzinfo | None) -> dt.datetime:
    """Naive local wall-clock time of ``stamp`` in the building's zone.

    A naive ``stamp`` is local time already and is returned as is. An aware one needs
    ``zone`` (else ``TimestampError``) and is converted to it.
    """
    if stamp.tzinfo is None:
        return stamp
    if zone is None:
        raise TimestampError(
            f"timestamp {stamp.isoformat()} carries a UTC offset, but no building time zone is set; "
            "set it (an IANA name such as 'Europe/Brussels' or an offset such as '+01:00') so that "
            "the readings are converted to local time")
    return stamp.astimezone(zone).replace(tzinfo=None)


def format_period(seconds: float, *, adjective: bool = False) -> str:
    """A sampling period for people: 3600 -> '1 h', 900 -> '15 min', 30 -> '30 s'
    (``adjective=True``: '1-h', '15-min', as in "a 15-min step")."""
    s = float(seconds)
    if s >= 3600 and s % 3600 == 0:
        value, unit = s / 3600, "h"
    elif s >= 60 and s % 60 == 0:
        value, unit = s / 60, "min"
    else:
        value, unit = s, "s"
    return f"{value:g}{'-' if adjective else ' '}{unit}"
