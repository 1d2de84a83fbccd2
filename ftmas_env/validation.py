"""Checks of user-given values, each raising an ``FTMASError`` subclass that names the field and the fix.

One place for the rules every input path shares: real finite numbers, integers, known keys, nested
arrays without NaN, and a memory estimate made before anything large is allocated.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping

import numpy as np

from ftmas_env.errors import FTMASError, ScenarioError, suggest

#: Fraction of the machine's physical memory a single engine may plan to allocate.
MEMORY_FRACTION = 0.5


def real_matrix(rows, size: int) -> np.ndarray | None:
    """``rows`` as a (size, size) float array if it is a list of ``size`` lists of ``size`` real numbers (no
    strings, no booleans); None otherwise (the caller names the field and the shape in its error)."""
    if not _is_list(rows, size) or not all(_is_list(row, size) for row in rows):
        return None
    if not all(isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) for row in rows for v in row):
        return None
    return np.array(rows, dtype=float).reshape(size, size)


def _is_list(value, size: int) -> bool:
    return isinstance(value, (list, tuple, np.ndarray)) and len(value) == size


def real_number(value, field: str, *, minimum: float | None = None, positive: bool = False,
                allow_inf: bool = False, error: type[FTMASError] = ScenarioError) -> float:
    """``value`` as a float; it must be a real number (not a bool or a string), finite unless ``allow_inf``,
    > 0 if ``positive``, >= ``minimum`` if given."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise error(f"{field} must be a real number, got {value!r} ({type(value).__name__})")
    x = float(value)
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise error(f"{field} must be a finite number, got {value!r}")
    if positive and not x > 0:
        raise error(f"{field} must be positive (> 0), got {value!r}")
    if minimum is not None and not x >= minimum:
        raise error(f"{field} must be >= {minimum:g}, got {value!r}")
    return x


def integer(value, field: str, *, minimum: int | None = None, error: type[FTMASError] = ScenarioError) -> int:
    """``value`` as an int; floats with an integer value are accepted, 1.5, '2', True and NaN are not."""
    if isinstance(value, (bool, np.bool_)):
        raise error(f"{field} must be an integer, got {value!r}")
    if isinstance(value, (numbers.Integral, np.integer)):
        out = int(value)
    elif isinstance(value, (numbers.Real, np.floating)) and math.isfinite(value) and float(value).is_integer():
        out = int(value)
    else:
        raise error(f"{field} must be an integer, got {value!r} ({type(value).__name__})")
    if minimum is not None and out < minimum:
        raise error(f"{field} must be an integer >= {minimum}, got {value!r}")
    return out


def check_keys(mapping, valid, where: str, error: type[FTMASError] = ScenarioError) -> None:
    """Every key of ``mapping`` must be in ``valid``; the error names the key, a close match and the valid ones."""
    if not isinstance(mapping, Mapping):
        raise error(f"{where} must be a mapping of {sorted(valid)}, got {type(mapping).__name__}")
    for key in mapping:
        if key not in valid:
            raise error(f"unknown key {key!r} in {where}{suggest(key, valid)}; valid keys: {', '.join(sorted(valid))}")


def check_finite_tree(value, path: str, error: type[FTMASError] = ScenarioError) -> None:
    """Every number in a nested structure of dicts and lists must be finite; the error gives its path."""
    if isinstance(value, dict):
        for key, item in value.items():
            check_finite_tree(item, f"{path}.{key}" if path else str(key), error)
    elif isinstance(value, (list, tuple)):
        if len(value) > 64 and _all_finite(value):  # a long list of numbers (pinning, edges) in one pass
            return
        for i, item in enumerate(value):
            check_finite_tree(item, f"{path}[{i}]", error)
    elif isinstance(value, np.ndarray):
        if value.dtype.kind in "fc" and not np.all(np.isfinite(value)):
            bad = np.argwhere(~np.isfinite(value))[0]
            raise error(f"{path}{list(bad.tolist())} is {value[tuple(bad)]!r}: every number must be finite")
    elif isinstance(value, (numbers.Real, np.floating)) and not isinstance(value, bool):
        try:
            finite = math.isfinite(float(value))
        except OverflowError:  # an integer beyond float64 (a JSON file may hold one)
            raise error(f"{path} is an integer of {len(str(abs(value)))} digits, beyond float64: every number in a "
                        "scenario must be finite") from None
        if not finite:
            raise error(f"{path} is {value!r}: every number in a scenario must be finite")


def _all_finite(value: list | tuple) -> bool:
    """True if ``value`` reads as a float array whose every entry is finite; False also where it does not read
    as one (text, mappings, ragged lists), so that the walk of ``check_finite_tree`` decides and names the item."""
    try:
        return bool(np.isfinite(np.asarray(value, dtype=np.float64)).all())
    except (TypeError, ValueError, OverflowError):
        return False


def physical_memory_bytes() -> int:
    """Physical memory of this machine in bytes (a large number where the OS does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 40


def check_memory(nbytes: float, what: str, fix: str, error: type[FTMASError] = ScenarioError) -> None:
    """Refuse, before allocating, a plan of ``nbytes`` above MEMORY_FRACTION of the physical memory."""
    limit = MEMORY_FRACTION * physical_memory_bytes()
    if nbytes > limit:
        raise error(f"{what} would need about {nbytes / 2**30:.3g} GiB, more than {MEMORY_FRACTION:.0%} of this "
                    f"machine's {physical_memory_bytes() / 2**30:.3g} GiB: {fix}")
