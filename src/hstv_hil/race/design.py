"""Orders of the laws for a campaign's drivers: a Williams design.

A Williams design is a set of orders (rows) of n treatments in which every treatment appears
once in every position (a Latin square) and every treatment is followed by every other one
equally often (balanced for first-order carry-over). For even n, n rows do it: the first row
is 0, 1, n-1, 2, n-2, 3, ... and row r adds r (mod n) to each entry. For odd n the square
alone cannot be balanced; it is joined by its mirror image (each row reversed): 2n rows.
Drivers take the rows in the order they arrive (the first driver row 0, ...): a study is
balanced when its number of drivers is a multiple of the number of rows.
"""

from __future__ import annotations


def williams_rows(n: int) -> list[list[int]]:
    if n < 1:
        raise ValueError(f"n = {n}: a design needs at least one treatment")
    first = [0]
    low, high = 1, n - 1
    while len(first) < n:
        first.append(low)
        low += 1
        if len(first) < n:
            first.append(high)
            high -= 1
    rows = [[(t + r) % n for t in first] for r in range(n)]
    if n % 2:
        rows += [row[::-1] for row in rows]
    return rows


def canonical_name(name: str) -> str:
    """Names compared as people mean them: case and runs of spaces do not matter."""
    return " ".join(name.split()).casefold()
