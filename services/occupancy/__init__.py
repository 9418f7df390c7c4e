"""Occupancy / error-injector service: actual occupancy every 30 s, predicted every 10 min."""
