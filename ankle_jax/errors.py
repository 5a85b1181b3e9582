"""The one exception type for bad input at the boundary (files, CLI).

Jitted code never raises: it returns violation ratios and validity flags instead.
"""


class InputError(ValueError):
    """Bad user input; the message is one line and names the offending field."""


def read_toml(path, field: str) -> dict:
    """Parse a TOML file at the boundary; unreadable or invalid files are one-line InputErrors."""
    import tomllib

    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except OSError as e:
        raise InputError(f"{field}: cannot read {path}: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{field}: {path} is not valid TOML: {e}") from None
