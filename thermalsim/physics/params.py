"""Physical parameters of the plant, each with its source.

References
----------
[1] M. Jain, R. K. Kalaimani, S. Keshav, C. Rosenberg, "Using personal environmental comfort
    systems to mitigate the impact of occupancy prediction errors on HVAC performance",
    Energy Informatics 1:60 (2018). Tables 2 and 3.
[2] The original ThermalSim configuration (values listed in docs/physics.md).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Mapping


@dataclass(frozen=True)
class PhysicalParams:
    """Per-room thermal and AHU parameters. Units in the field names.

    The paper prints alpha in kJ/(K s) which is kW/K; C in kJ/K; Q in kW.
    """

    rho_kg_m3: float = 1.204            # air density, [1] Table 2
    sigma_kj_kg_k: float = 1.003        # specific heat of air, [1] Table 2
    c_room_kj_k: float = 2000.0         # room thermal capacity C, [1] Table 2
    c_oc_kj_k: float = 200.0            # occupied-region capacity C_oc, [1] Table 3
    alpha_ex_kw_k: float = 0.048        # room-outside heat transfer, [1] Table 2
    alpha_in_kw_k: float = 0.1425       # occupied-unoccupied coupling, [1] Table 3
    q_ap_kw: float = 0.1                # appliance load while occupied, [1] Table 2
    q_oc_kw: float = 0.1                # occupant load, [1] Table 2
    q_he_kw: float = 0.7                # SPOT heater power at full duty, [1] Table 3
    eta_heating: float = 0.9            # heating-coil efficiency, [2]
    eta_cooling: float = 0.9            # cooling-coil efficiency, [2]
    k_fan_kw_s2_m6: float = 0.094       # supply-fan coefficient (P_fan = k_f V^2), [2]

    @property
    def rho_sigma_kj_m3_k(self) -> float:
        """Volumetric heat capacity of air rho*sigma [kJ/(m^3 K)]; times a flow in m^3/s gives kW/K."""
        return self.rho_kg_m3 * self.sigma_kj_kg_k

    def validate(self) -> None:
        """Raise ValueError naming the field if a parameter is non-physical."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or value != value:
                raise ValueError(f"parameter {f.name!r} must be a finite number, got {value!r}")
            if value <= 0 and f.name not in ("q_ap_kw", "q_oc_kw", "q_he_kw"):
                raise ValueError(f"parameter {f.name!r} must be > 0, got {value!r}")
            if value < 0:
                raise ValueError(f"parameter {f.name!r} must be >= 0, got {value!r}")
        if self.c_oc_kj_k >= self.c_room_kj_k:
            raise ValueError(
                f"c_oc_kj_k ({self.c_oc_kj_k}) must be smaller than c_room_kj_k ({self.c_room_kj_k})"
            )
        for name in ("eta_heating", "eta_cooling"):
            if getattr(self, name) > 1.0:
                raise ValueError(f"parameter {name!r} is an efficiency and must be <= 1")

    def with_overrides(self, overrides: Mapping[str, Any]) -> "PhysicalParams":
        """A copy with some fields replaced; unknown names are rejected by name."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"unknown physical parameter(s) {unknown}; known: {sorted(known)}")
        new = replace(self, **{k: float(v) for k, v in overrides.items()})
        new.validate()
        return new

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


PAPER_PARAMS = PhysicalParams()

PARAMETER_SOURCES: dict[str, str] = {
    "rho_kg_m3": "paper Table 2",
    "sigma_kj_kg_k": "paper Table 2",
    "c_room_kj_k": "paper Table 2",
    "c_oc_kj_k": "paper Table 3",
    "alpha_ex_kw_k": "paper Table 2",
    "alpha_in_kw_k": "paper Table 3",
    "q_ap_kw": "paper Table 2",
    "q_oc_kw": "paper Table 2",
    "q_he_kw": "paper Table 3",
    "eta_heating": "original ThermalSim configuration (docs/physics.md)",
    "eta_cooling": "original ThermalSim configuration (docs/physics.md)",
    "k_fan_kw_s2_m6": "original ThermalSim configuration (docs/physics.md)",
}
