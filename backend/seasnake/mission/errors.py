"""Errors of planning and running a mission."""

from __future__ import annotations

from seasnake.errors import SeasnakeError


class MissionRunError(SeasnakeError, ValueError):
    """A mission that cannot be planned or run (missing terrain, a segment without what it
    needs); the message names the field or segment and the value."""
