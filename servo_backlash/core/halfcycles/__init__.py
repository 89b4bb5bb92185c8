"""Half cycles measured from events or samples (eq. 28): the analyzer, a recorded run's
analysis and how it ended."""
