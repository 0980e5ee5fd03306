"""Numbers as the window prints them: never "-0.0" (a rounding of -1e-9 is not negative)."""

from __future__ import annotations


def signed(value: float, digits: int = 2) -> str:
    """+1.23 / -0.40 / 0.00."""
    rounded = round(value, digits)
    return f"{rounded:+.{digits}f}" if rounded != 0 else f"{0:.{digits}f}"


def plain(value: float, digits: int = 1, width: int = 0) -> str:
    """12.3 / -4.0 / 0.0, right-aligned in ``width``."""
    rounded = round(value, digits) or 0.0  # -0.0 is falsy: it becomes 0.0
    return f"{rounded:{width}.{digits}f}"


def lap_clock(seconds: float) -> str:
    """1:02.34 (minutes only from one minute on)."""
    minutes, rest = divmod(max(seconds, 0.0), 60.0)
    return f"{int(minutes)}:{rest:05.2f}" if minutes else f"{rest:.2f}"
