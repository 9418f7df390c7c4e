"""Runtime: the bus (Zenoh or in-process), the service framework and the run drivers."""
