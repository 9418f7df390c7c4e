"""Exit codes of every ``thermalsim`` command and service process (the table in
docs/exit-codes.md). One table, so that scripts and campaign drivers can tell a bad input
from a fault from an interruption without parsing messages."""
from __future__ import annotations

import enum


class ExitCode(enum.IntEnum):
    #: the command did what was asked; a run's recording is complete (``<run>.mcap``)
    OK = 0
    #: a fault part-way: a service died or stalled, an internal error; a recording is kept
    #: and labelled (``.aborted.mcap``), results are not reported as complete
    FAULT = 1
    #: bad input: scenario, building or data file, recording, command-line usage. The message
    #: names the file, line or field; nothing was run or written
    BAD_INPUT = 2
    #: a service process stopped because the coordinator or a peer it needs was lost
    PEER_LOST = 3
    #: an output could not be written (disk full, unwritable folder): the message names the
    #: path; no complete-looking partial output is left behind
    OUTPUT_ERROR = 4
    #: stopped by SIGINT / SIGTERM; the recording is labelled ``.interrupted.mcap``
    INTERRUPTED = 130
