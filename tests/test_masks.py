"""The cheap reductions of per-leg arrays (firmware_py/masks.py) answer as numpy does."""
import numpy as np

from hexapod.firmware_py import masks


def test_the_mask_helpers_answer_as_numpy():
    """``any_set`` / ``all_set`` / ``count`` give numpy's answers on every (6,) boolean
    mask, ``any_set`` / ``all_set`` also on float arrays (tiny and negative values)."""
    for bits in range(64):
        m = np.array([(bits >> i) & 1 for i in range(6)], bool)
        assert masks.any_set(m) is bool(m.any()) and masks.all_set(m) is bool(m.all())
        assert masks.count(m) == int(m.sum())
        a = np.where(m, -1e-300, 0.0)
        assert masks.any_set(a) is bool(a.any()) and masks.all_set(a) is bool(a.all())
    assert masks.any_set(np.zeros((6, 2)).ravel()) is False
    assert masks.all_set(np.zeros(0, bool)) is True and masks.count(np.zeros(0, bool)) == 0
