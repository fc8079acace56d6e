"""The status of a run: the exact strings the store writes (its ``runs.status`` column), and
nothing else: the runner, the worker, the server and the viewer compare against these."""

from __future__ import annotations

from enum import StrEnum


class RunStatus(StrEnum):
    """A run's status. ``queued`` -> ``running`` -> ``completed`` | ``failed`` | ``cancelled``;
    ``interrupted``: the server stopped while it was queued or running (set on the next start)."""

    QUEUED = "queued"
    RUNNING = "running"
    COMPLETED = "completed"
    FAILED = "failed"
    CANCELLED = "cancelled"
    INTERRUPTED = "interrupted"

    @property
    def active(self) -> bool:
        """Queued or running: the run may still change."""
        return self in ACTIVE

    @property
    def finished(self) -> bool:
        return not self.active


ACTIVE = frozenset({RunStatus.QUEUED, RunStatus.RUNNING})
ENDINGS = (RunStatus.COMPLETED, RunStatus.FAILED, RunStatus.CANCELLED)
"""What a run ends as (``Store.finish_run``); ``interrupted`` is set by the store alone."""
