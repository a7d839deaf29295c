"""Tests on the controller's small arrays (one value per leg), at numpy's answer.

``ndarray.any()``, ``all()`` and ``sum()`` go through Python-level dispatch
(``numpy/core/_methods.py``) on numpy < 2: about 1.3 us each on CPython 3.8,
and a tick with touch-down and the ground model asks some twenty of them of
(6,)-sized masks. ``tolist()`` and a builtin give the same answer in a sixth of
the time. For 1-D arrays only (``ravel()`` a 2-D one first: the rows of a
nested list are all true); ``count`` is for boolean masks (a float sum in
Python adds in another order than numpy's pairwise sum)."""
import numpy as np


def any_set(a: np.ndarray) -> bool:
    """``bool(a.any())`` of a 1-D array."""
    return any(a.tolist())


def all_set(a: np.ndarray) -> bool:
    """``bool(a.all())`` of a 1-D array."""
    return all(a.tolist())


def count(mask: np.ndarray) -> int:
    """``int(mask.sum())`` of a 1-D boolean mask: how many are set."""
    return sum(mask.tolist())
