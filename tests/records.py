"""Comparing records (CSV rows, JSON summaries) written on another machine.

Fixtures recorded on one CPU do not match another bit for bit: XLA's CPU code rounds
float32 differently across processors (measured on an AMD EPYC against fixtures recorded
on an earlier machine: at most 2e-6 relative in training rows, 1.2e-5 in an evaluation
mean over 4 episodes). Outcomes, step counts and every other integer stay exact, so
integers and text are compared exactly and only decimals within a tolerance.
"""

from __future__ import annotations

import math

REL, ABS = 1e-4, 1e-5


def _number(value):
    """``value`` as an int or a float where it is one (CSV cells are text), else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return value
    if isinstance(value, str):
        for kind in (int, float):
            try:
                return kind(value)
            except ValueError:
                pass
    return None


def assert_records_close(got, want, rel: float = REL, abs_: float = ABS, where: str = "") -> None:
    """``got == want`` with decimals equal to ``rel``/``abs_`` (NaN equals NaN); raise an
    AssertionError naming the first differing place otherwise."""
    if isinstance(want, dict):
        keys = f"{where or 'root'}: keys {sorted(got)} != {sorted(want)}" if isinstance(got, dict) else where
        assert isinstance(got, dict) and set(got) == set(want), keys
        for key in want:
            assert_records_close(got[key], want[key], rel, abs_, f"{where}.{key}")
        return
    if isinstance(want, list | tuple):
        assert isinstance(got, list | tuple) and len(got) == len(want), f"{where or 'root'}: lengths differ"
        for i, (a, b) in enumerate(zip(got, want, strict=True)):
            assert_records_close(a, b, rel, abs_, f"{where}[{i}]")
        return
    a, b = _number(got), _number(want)
    if (isinstance(a, float) or isinstance(b, float)) and a is not None and b is not None:
        if math.isnan(a) and math.isnan(b) or math.isclose(a, b, rel_tol=rel, abs_tol=abs_):
            return
    assert got == want, f"{where or 'root'}: {got!r} != {want!r}"
