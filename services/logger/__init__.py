"""Logger service: records every topic of the run to MCAP."""
