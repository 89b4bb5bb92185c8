"""Where the analysis node takes its half cycles from: the plant's exact events, or samples.

``SourceChoice`` keeps the ``source`` parameter (``Source``) and what decides ``auto``: events
while some node publishes them, or once one has come, else ``joint_states`` samples alone;
``in_use`` is the source taken now (EVENTS or SAMPLES), also reported on /diagnostics.
"""

from __future__ import annotations

import enum

__all__ = ['Source', 'SourceChoice']


class Source(enum.Enum):
    """A value of the ``source`` parameter (its string is ``value``)."""

    AUTO = 'auto'
    EVENTS = 'events'
    SAMPLES = 'samples'


class SourceChoice:
    """The ``source`` parameter's ``setting`` and, for AUTO, whether events are there."""

    def __init__(self, setting: str) -> None:
        self.setting = Source(setting)
        self._events_seen = False  # an event has come (AUTO then stays with events)
        self._publisher = False  # some node publishes events (at the last check)

    @property
    def in_use(self) -> Source:
        """EVENTS or SAMPLES: what the analysis takes now."""
        if self.setting is not Source.AUTO:
            return self.setting
        return Source.EVENTS if self._events_seen or self._publisher else Source.SAMPLES

    def event(self) -> bool:
        """An event came; True if the analysis takes it (every setting but SAMPLES)."""
        if self.setting is Source.SAMPLES:
            return False
        self._events_seen = True
        return True

    def publisher(self, present: bool) -> bool:
        """Whether some node publishes events now; True if one just appeared (the half-cycle
        chain then restarts: it never mixes samples and events)."""
        appeared = present and not self._publisher
        self._publisher = present
        return appeared
