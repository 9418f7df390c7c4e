"""Coordinator (clock): router-mode Zenoh session, lockstep ticks, liveliness of all services."""
