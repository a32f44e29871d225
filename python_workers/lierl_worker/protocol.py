"""The worker's progress line protocol: one JSON object per stdout line, read by `lierl run`.

Every line has ``"event"`` (``start``, ``progress``, ``eval``, ``done``) and ``"job_id"``; the other
keys are listed in docs/protocol.md. Anything else the worker prints goes to stderr.
"""

from __future__ import annotations

import json
import sys


def emit(event: str, job_id: str, **fields) -> None:
    line = json.dumps({"event": event, "job_id": job_id, **fields}, separators=(",", ":"))
    sys.stdout.write(line + "\n")
    sys.stdout.flush()
