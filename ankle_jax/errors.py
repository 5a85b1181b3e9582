"""The one exception type for bad input at the boundary (files, CLI).

Jitted code never raises: it returns violation ratios and validity flags instead.
"""


class InputError(ValueError):
    """Bad user input; the message is one line and names the offending field."""
