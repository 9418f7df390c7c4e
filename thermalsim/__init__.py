"""ThermalSim."""
