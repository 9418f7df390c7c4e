"""MCAP recording: writer (logger), reader (analyser) and the RunData arrays."""
