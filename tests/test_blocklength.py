"""Finite blocklength (eq. 52, 70-72) and the channel (eq. 69)."""
import math

import pytest
from scipy.stats import norm

from scc.models.blocklength import (allocate, blocklength, dispersion, per_link_target, q_function,
                             q_inverse, success_probability)
from scc.models.channel import mean_snr


def eq72_as_printed(p, gamma, d):
    v = 1 - (1 + gamma) ** -2
    c = math.log2(1 + gamma)
    z = (norm.isf(1 - p) / math.log(2)) ** 2
    return 2 * d / (v / d * z + 2 * c - math.sqrt(v**2 / d**2 * z**2 + 4 * c * v / d * z))


@pytest.mark.parametrize("x", [-3.0, -0.5, 0.0, 0.7, 2.0, 5.0])
def test_q_function_is_gaussian_tail(x):
    assert q_function(x) == pytest.approx(norm.sf(x), rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("p", [1e-12, 1e-4, 0.0169, 0.3, 0.5, 0.9, 1 - 1e-9])
def test_q_inverse_is_the_gaussian_tails_inverse(p):
    assert q_inverse(p) == pytest.approx(norm.isf(p), rel=1e-12, abs=1e-12)
    assert q_function(q_inverse(p)) == pytest.approx(p, rel=1e-9)


def test_mean_snr_is_17_db():
    assert 10 * math.log10(mean_snr(30, -107, -60, 1000, 2)) == pytest.approx(17.0)


@pytest.mark.parametrize("p,gamma", [(0.95 ** (1 / 3), 50.0), (0.9, 3.0), (0.7, 0.5), (0.99, 200.0)])
def test_blocklength_inverts_success_probability(p, gamma):
    th = blocklength(q_inverse(1 - p), gamma, 256.0)
    assert th == pytest.approx(eq72_as_printed(p, gamma, 256), rel=1e-9)
    assert success_probability(th, gamma, 256.0) == pytest.approx(p, abs=1e-9)
    # one symbol fewer gives a lower success rate: the allocation is the minimum
    assert success_probability(th - 1, gamma, 256.0) < p


def test_hand_value_at_high_snr():
    # gamma large: V -> 1; theta ~ D/C + corrections; check against direct formula
    gamma, d = 1000.0, 256.0
    c = math.log2(1 + gamma)
    z = norm.isf(0.01)
    a = z * math.sqrt(dispersion(gamma)) / math.log(2)
    y = (a + math.sqrt(a * a + 4 * c * d)) / (2 * c)      # sqrt(theta) solves C y^2 - a y - D = 0
    assert blocklength(q_inverse(0.01), gamma, d) == pytest.approx(y * y, rel=1e-12)


def test_allocate_caps_deep_fades():
    qi = q_inverse(1 - per_link_target(0.95))
    th, hit = allocate(qi, 50.0, 256.0, 2000.0, False)
    assert not hit and th == blocklength(qi, 50.0, 256.0) and th != math.ceil(th)
    th, hit = allocate(qi, 50.0, 256.0, 2000.0, True)
    assert not hit and th == math.ceil(blocklength(qi, 50.0, 256.0))
    th, hit = allocate(qi, 0.01, 256.0, 2000.0, False)
    assert hit and th == 2000.0
    assert success_probability(th, 0.01, 256.0) < 0.5   # the cap really costs reliability
    assert per_link_target(0.95) ** 3 == pytest.approx(0.95)
