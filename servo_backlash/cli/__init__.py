"""The ``servo-backlash`` command line: parsers here, work in ``command(...)`` functions."""
