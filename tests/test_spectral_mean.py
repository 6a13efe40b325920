"""The spectral cross-check's Goodman correction follows the time domain's mean-stress rule,
``compressive_mean_benefit`` included (issue 14, item 6).
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as ss

from fatigue_node.materials import load_material
from fatigue_node.rainflow import extract_cycles
from fatigue_node.sn import SNCurve, equivalent_amplitude
from fatigue_node.spectral import (dirlik_damage, goodman_factor, narrow_band_damage,
                                   spectral_cross_check)


@pytest.mark.parametrize('benefit', [False, True])
def test_goodman_factor_is_the_time_domain_rule(benefit):
    mat = load_material()
    for mean in (-400e6, -50e6, 0.0, 120e6, 0.9 * mat.ultimate_strength):
        ref = float(equivalent_amplitude(1.0, mean, mat, 'goodman', benefit))
        assert goodman_factor(mean, mat, benefit) == pytest.approx(ref, rel=1e-14)


def _psd(mean):
    b, a = ss.butter(4, [1, 40], btype='band', fs=200.0)
    y = ss.lfilter(b, a, np.random.default_rng(5).standard_normal(100000))
    y = y / y.std() * 100e6 + mean
    f, G = ss.welch(y, fs=200.0, nperseg=1024)
    return y, f, G


def test_compressive_mean_benefit_in_the_spectral_damage():
    mat = load_material()
    mean = -200e6
    y, f, G = _psd(mean)
    k = -1.0 / mat.fatigue_strength_exponent
    g = 1.0 / (1.0 + 200e6 / mat.ultimate_strength)
    for fn in (dirlik_damage, narrow_band_damage):
        d0 = fn(f, G, 100.0, mat, mean=0.0)
        assert fn(f, G, 100.0, mat, mean=mean) == pytest.approx(d0, rel=1e-12)
        assert fn(f, G, 100.0, mat, mean=mean, compressive_mean_benefit=True) == \
            pytest.approx(d0 * g ** k, rel=1e-12)
    sc = spectral_cross_check(f, G, 100.0, mat, mean, compressive_mean_benefit=True)
    assert sc['dirlik_damage'] == pytest.approx(
        dirlik_damage(f, G, 100.0, mat, mean=0.0) * g ** k, rel=1e-12)
    # the time domain moves the same way by about the same factor (cycle means scatter about
    # the static mean, so not exactly)
    cycles = extract_cycles(y)
    ratio_td = SNCurve(mat, 'goodman', compressive_mean_benefit=True).damage(cycles) / \
        SNCurve(mat, 'goodman').damage(cycles)
    assert ratio_td == pytest.approx(g ** k, rel=0.3)
