"""Capturability bounds (3.74-3.92): closed forms against their recursions, the index slip of (3.92), convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bruce.control.dcm.viability import (KEYS, capture_bounds, capture_bounds_recursive, offset_box,
                                          viability_kernel)

OM = math.sqrt(9.81 / 0.8)
LX, LYL, LYR = (-0.5, 0.5), (-0.4, -0.05), (0.05, 0.4)   # Table 3.2


@pytest.mark.parametrize("lims", [(LX, LYL, LYR), ((-0.2, 0.3), (-0.25, -0.04), (0.03, 0.2)),
                                  ((0.0, 0.4), (-0.1, 0.05), (-0.05, 0.3))])
def test_closed_forms_match_recursions(lims):
    for M in range(0, 13):
        cf = capture_bounds(OM, 0.2, *lims, steps=M)
        rec = capture_bounds_recursive(OM, 0.2, *lims, steps=M)
        for k in KEYS:
            assert cf[k] == pytest.approx(rec[k], abs=1e-14), (M, k)


def test_m_step_bounds_converge_to_infinite_step_bound():
    inf = capture_bounds(OM, 0.2, LX, LYL, LYR)
    eta = math.exp(OM * 0.2)
    prev = None
    for M in range(1, 41):
        b = capture_bounds(OM, 0.2, LX, LYL, LYR, steps=M)
        err = max(abs(b[k] - inf[k]) for k in KEYS)
        assert err <= 1.0 * eta ** (-(M - 1)) + 1e-15
        if prev is not None:
            assert err <= prev + 1e-15
        prev = err
    assert prev < 1e-6
    # the dissertation's closed forms (3.79), (3.86), (3.90)
    assert inf["x_max"] == pytest.approx(LX[1] / (eta - 1))
    assert inf["y_max_right"] == pytest.approx((eta * LYR[1] + LYL[1]) / (eta**2 - 1))
    assert inf["y_max_left"] == pytest.approx((eta * LYL[1] + LYR[1]) / (eta**2 - 1))


def test_index_slip_in_3_92_is_corrected():
    eta = math.exp(OM * 0.2)
    inf = capture_bounds(OM, 0.2, LX, LYL, LYR)
    printed = (eta * LYR[0] + LYL[0]) / (eta**2 - 1)          # (3.92) as printed
    corrected = (eta * LYL[0] + LYR[0]) / (eta**2 - 1)        # from (3.91) and the recursion
    rec = capture_bounds_recursive(OM, 0.2, LX, LYL, LYR, steps=400)
    assert inf["y_min_left"] == pytest.approx(corrected)
    assert rec["y_min_left"] == pytest.approx(corrected)
    assert abs(printed - corrected) > 0.05
    # mirrored limits give mirrored bounds
    assert inf["y_min_left"] == pytest.approx(-inf["y_max_right"])


def _greedy_survives(b0: float, leg: str, eta: float, n: int = 60) -> bool:
    """1-D lateral LIP, no flight: always step as far as allowed toward the DCM; does b stay bounded?"""
    b = b0
    for _ in range(n):
        lo, hi = (LYL if leg == "l" else LYR)
        xi = eta * b                         # DCM at the end of the stance, relative to the stance foot
        L = min(max(xi, lo), hi)             # best reachable foothold (b_next = xi - L)
        b = xi - L
        leg = "r" if leg == "l" else "l"
        if abs(b) > 10:
            return False
    return True


def test_infinite_step_bound_separates_viable_from_falling():
    eta = math.exp(OM * 0.2)
    inf = capture_bounds(OM, 0.2, LX, LYL, LYR)
    for leg in ("l", "r"):
        lo, hi = offset_box(inf, leg)
        assert _greedy_survives(hi[1] - 1e-6, leg, eta)
        assert not _greedy_survives(hi[1] + 1e-4, leg, eta)
        assert _greedy_survives(lo[1] + 1e-6, leg, eta)
        assert not _greedy_survives(lo[1] - 1e-4, leg, eta)


def test_viability_kernel_is_footstep_region_plus_offset_limits():
    lo, hi = viability_kernel(OM, 0.2, "l", LX, LYL, LYR)
    inf = capture_bounds(OM, 0.2, LX, LYL, LYR)
    np.testing.assert_allclose(lo, [LX[0] + inf["x_min"], LYL[0] + inf["y_min_right"]])
    np.testing.assert_allclose(hi, [LX[1] + inf["x_max"], LYL[1] + inf["y_max_right"]])


def test_bad_arguments_raise():
    with pytest.raises(ValueError):
        capture_bounds(OM, 0.0, LX, LYL, LYR)
    with pytest.raises(ValueError):
        capture_bounds(OM, 0.2, LX, LYL, LYR, steps=1.5)
