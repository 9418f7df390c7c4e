"""Features of an erroneous occupancy prediction that drive a controller's discomfort.

The paper's error level (§4.2) is one number, the normalised Hamming distance between the
predicted and the actual day. Two predictions at the same distance can hurt comfort very
differently: a prediction that has the room occupied *later* than it really is leaves a
predictive controller without its pre-heating (or pre-cooling) when the occupants arrive,
while one that has it occupied *more* only costs energy. The functions here describe a
prediction against its actual day by what it gets wrong, in units a reader can check by
hand (docs/results/error-levels.md uses them to explain campaign robustness):

* arrival: first occupied sample [h after midnight] of the actual and the predicted day,
  and the delay ``predicted - actual`` [h] (positive = predicted late);
* departure: last occupied sample + 1 [h]; ``departure_early_h = actual - predicted`` [h];
* under-prediction: actual occupied samples predicted empty [% of occupied samples];
  over-prediction: actual empty samples predicted occupied [% of empty samples];
* the first occupied hour: of the 120 samples of 30 s from the actual arrival, how many are
  occupied and predicted empty [min];
* the longest run of consecutive under-predicted samples [h];
* state changes (flips) per day of the actual and of the predicted string;
* for a zone of rooms that share one air supply (:func:`zone_features`): the occupied
  room-time during which no room of the zone is predicted occupied, and the zone's arrival
  delay - what a controller that serves the zone when any room is predicted occupied misses.

All functions are pure and take one day of 30-s samples (``uint8`` 0/1, docs/occupancy.md §1).
"""
from __future__ import annotations

import numpy as np

from thermalsim.occupancy.strings import SAMPLES_PER_DAY, TICK_S, as_bits

__all__ = ["FEATURE_UNITS", "ZONE_FEATURE_UNITS", "controller_view", "zone_features", "first_occupied_h", "last_occupied_h", "flips", "longest_run", "pattern_features",
           "source_family"]

_H_PER_SAMPLE = TICK_S / 3600.0
_FIRST_HOUR_SAMPLES = int(3600 // TICK_S)

#: every key of :func:`pattern_features` with its unit
FEATURE_UNITS: dict[str, str] = {
    "achieved_error_pct": "% of the day's samples that differ",
    "actual_occupied_h": "h occupied in the actual day",
    "actual_arrival_h": "h after midnight (first occupied sample)",
    "predicted_arrival_h": "h after midnight (24 if the prediction is empty all day)",
    "arrival_delay_h": "h, predicted - actual arrival (positive: predicted late)",
    "actual_departure_h": "h after midnight (end of the last occupied sample)",
    "predicted_departure_h": "h after midnight (0 if the prediction is empty all day)",
    "departure_early_h": "h, actual - predicted departure (positive: predicted to leave early)",
    "under_pct": "% of actual occupied samples predicted empty",
    "over_pct": "% of actual empty samples predicted occupied",
    "first_hour_under_min": "min of the first hour after the actual arrival occupied and predicted empty",
    "longest_under_h": "h, longest run of consecutive occupied samples predicted empty",
    "flips_actual": "state changes per day of the actual string",
    "flips_predicted": "state changes per day of the predicted string",
}

#: every key of :func:`zone_features` with its unit
ZONE_FEATURE_UNITS: dict[str, str] = {
    "zone_uncovered_room_h": "room-hours occupied while no room of the zone is predicted occupied (10-min view)",
    "zone_uncovered_pct": "% of occupied room-time with no room of the zone predicted occupied",
    "zone_arrival_delay_h": "h, earliest predicted minus earliest actual arrival in the zone",
}


def _day(bits: np.ndarray, name: str) -> np.ndarray:
    b = as_bits(bits, name=name)
    if b.shape != (SAMPLES_PER_DAY,):
        raise ValueError(f"{name} must be one day of {SAMPLES_PER_DAY} samples, got shape {b.shape}")
    return b


def first_occupied_h(bits: np.ndarray) -> float:
    """Start of the first occupied 30-s sample [h after midnight]; NaN for an empty day."""
    nz = np.flatnonzero(_day(bits, "bits"))
    return float(nz[0] * _H_PER_SAMPLE) if nz.size else float("nan")


def last_occupied_h(bits: np.ndarray) -> float:
    """End of the last occupied 30-s sample [h after midnight]; NaN for an empty day."""
    nz = np.flatnonzero(_day(bits, "bits"))
    return float((nz[-1] + 1) * _H_PER_SAMPLE) if nz.size else float("nan")


def flips(bits: np.ndarray) -> int:
    """State changes within the day (0 -> 1 and 1 -> 0) [-]."""
    b = _day(bits, "bits").astype(np.int8)
    return int(np.count_nonzero(np.diff(b)))


def longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of consecutive ``True`` in a 1-D boolean array [samples]."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return 0
    edges = np.diff(np.concatenate(([0], m.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return int((ends - starts).max())


def pattern_features(actual: np.ndarray, predicted: np.ndarray) -> dict[str, float]:
    """What a predicted day gets wrong about the actual day (module docstring; units in
    :data:`FEATURE_UNITS`).

    Parameters
    ----------
    actual, predicted : array_like
        ``(2880,)`` 0/1 samples of 30 s of the same day and room.

    Returns
    -------
    dict of str to float
        The keys of :data:`FEATURE_UNITS`. For an actual day with nobody in it, arrival,
        departure and the first-hour feature are NaN and ``under_pct`` is 0.
    """
    a, p = _day(actual, "actual"), _day(predicted, "predicted")
    occ, emp = a == 1, a == 0
    under, over = occ & (p == 0), emp & (p == 1)
    arr_a, arr_p = first_occupied_h(a), first_occupied_h(p)
    dep_a, dep_p = last_occupied_h(a), last_occupied_h(p)
    if np.isnan(arr_p):                      # predicted empty all day: "arrives" at midnight, leaves at 0
        arr_p, dep_p = 24.0, 0.0
    if occ.any():
        i0 = int(np.flatnonzero(occ)[0])
        first_hour = float(np.count_nonzero(under[i0:i0 + _FIRST_HOUR_SAMPLES]) * TICK_S / 60.0)
    else:
        first_hour = float("nan")
    return {
        "achieved_error_pct": 100.0 * float(np.count_nonzero(a != p)) / SAMPLES_PER_DAY,
        "actual_occupied_h": float(np.count_nonzero(occ)) * _H_PER_SAMPLE,
        "actual_arrival_h": arr_a,
        "predicted_arrival_h": arr_p,
        "arrival_delay_h": arr_p - arr_a,
        "actual_departure_h": dep_a,
        "predicted_departure_h": dep_p,
        "departure_early_h": dep_a - dep_p,
        "under_pct": 100.0 * float(np.count_nonzero(under)) / max(int(np.count_nonzero(occ)), 1),
        "over_pct": 100.0 * float(np.count_nonzero(over)) / max(int(np.count_nonzero(emp)), 1),
        "first_hour_under_min": first_hour,
        "longest_under_h": longest_run(under) * _H_PER_SAMPLE,
        "flips_actual": float(flips(a)),
        "flips_predicted": float(flips(p)),
    }


def source_family(source: str) -> str:
    """The data set a pool string comes from or was generated like (docs/occupancy.md §4).

    ``"uci-occupancy-detection/datatest.txt"`` -> ``"uci-occupancy-detection"``; a generated
    string's label ``"generated:page2008-perday calibrated on arup-desk/x.csv (hold 1200 s) ..."``
    -> ``"arup-desk"``; a user's file ``"/data/office.csv"`` -> ``"office.csv"``.
    """
    s = source.split(" calibrated on ", 1)[1] if " calibrated on " in source else source
    s = s.split(" ", 1)[0].split("+", 1)[0]
    if s.startswith("/"):                    # a user's file: its name
        return s.rsplit("/", 1)[-1]
    return s.split("/", 1)[0]                # a bundled data set: its folder


def controller_view(predicted: np.ndarray) -> np.ndarray:
    """The prediction as the MPC sees it, back on the 30-s grid: the paper's 10-minute rule
    (an interval is occupied if any of its samples is, docs/occupancy.md §1), each 10-min
    value repeated over its 20 samples."""
    from thermalsim.occupancy.strings import forecast_10min

    p = _day(predicted, "predicted")
    return np.repeat(forecast_10min(p), len(p) // len(forecast_10min(p))).astype(np.uint8)


def zone_features(actual: dict[str, np.ndarray], predicted: dict[str, np.ndarray],
                  zones: dict[str, tuple[str, ...]]) -> dict[str, float]:
    """What a day's predictions get wrong for the air-handling zones as a whole.

    In a zone whose rooms share one supply (``damper = "equal-split"``: one flow and one
    supply temperature for every room) the controller heats or cools all its rooms as soon as
    ANY of them is predicted occupied; a room occupied while no room of its zone is predicted
    occupied gets nothing. Predictions are taken in the controller's 10-minute view
    (:func:`controller_view`).

    Parameters
    ----------
    actual, predicted : dict of str to array_like
        Per room, ``(2880,)`` 0/1 samples of 30 s of the same day.
    zones : dict of str to tuple of str
        Zone id -> its rooms.

    Returns
    -------
    dict of str to float
        ``zone_uncovered_room_h`` [room-hours]: summed over rooms, the occupied time during
        which no room of the room's zone is predicted occupied;
        ``zone_uncovered_pct`` [%]: the same as a share of all occupied room-time;
        ``zone_arrival_delay_h`` [h]: per zone, the earliest predicted arrival minus the
        earliest actual arrival, averaged over zones weighted by their rooms (a zone
        predicted empty all day "arrives" at 24 h).
    """
    uncovered, occupied, delays, weights = 0, 0, [], []
    for zone, rooms in zones.items():
        a = np.array([_day(actual[r], f"actual[{r!r}]") for r in rooms], dtype=bool)
        p = np.array([controller_view(predicted[r]) for r in rooms], dtype=bool)
        any_p = p.any(axis=0)
        uncovered += int(np.count_nonzero(a & ~any_p))
        occupied += int(np.count_nonzero(a))
        any_a = a.any(axis=0)
        if any_a.any():
            arr_p = float(np.flatnonzero(any_p)[0]) * _H_PER_SAMPLE if any_p.any() else 24.0
            delays.append(arr_p - float(np.flatnonzero(any_a)[0]) * _H_PER_SAMPLE)
            weights.append(len(rooms))
    return {
        "zone_uncovered_room_h": uncovered * _H_PER_SAMPLE,
        "zone_uncovered_pct": 100.0 * uncovered / occupied if occupied else 0.0,
        "zone_arrival_delay_h": float(np.average(delays, weights=weights)) if delays else float("nan"),
    }
