"""SPOT agent service: one process per room, a desk fan (summer) or heater (winter)."""
