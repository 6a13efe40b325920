"""S-N curve, mean-stress corrections and materials against hand-computed textbook values."""
import math

import numpy as np
import pytest

from fatigue_node.materials import Material, bundled_materials, load_material
from fatigue_node.sn import SNCurve, equivalent_amplitude
from msg_tools.errors import InputFileError, ParameterError

MPA = 1e6


@pytest.fixture
def aisi():
    return load_material('AISI1040')


def test_aisi1040_matches_thesis_table_5_1(aisi):
    assert aisi.ultimate_strength == 931 * MPA
    assert aisi.fatigue_strength_coefficient == 1240 * MPA
    assert aisi.fatigue_strength_exponent == -0.07
    assert aisi.youngs_modulus == 200e9
    assert aisi.cyclic_strength_coefficient == 1434 * MPA
    assert aisi.cyclic_strain_hardening_exponent == 0.14
    assert aisi.fatigue_ductility_coefficient == 0.66
    assert aisi.fatigue_ductility_exponent == -0.69
    assert 'AISI1040' in bundled_materials()


def test_basquin_life(aisi):
    sn = SNCurve(aisi, 'none')
    # sigma_a = 1240 MPa (2N)^-0.07 at N = 1e6 cycles: 1240 * 2e6**-0.07 = 449.1 MPa
    # (exp(-0.07 ln 2e6) = 0.36218)
    sa = 1240 * MPA * (2e6) ** -0.07
    assert sa / MPA == pytest.approx(449.11, abs=0.01)
    assert sn.cycles_to_failure(sa) == pytest.approx(1e6, rel=1e-12)
    # one cycle at sigma'_f fails at N = 1/2 (a reversal)
    assert sn.cycles_to_failure(1240 * MPA) == pytest.approx(0.5)
    assert sn.cycles_to_failure(0.0) == math.inf


@pytest.mark.parametrize('method, sa, sm, expected', [
    ('goodman', 100.0, 465.5, 200.0),                  # sm = Su/2 doubles sigma_a
    ('gerber', 100.0, 465.5, 100.0 / 0.75),
    ('morrow', 100.0, 620.0, 200.0),                   # sm = sigma'_f / 2
    ('swt', 100.0, 100.0, math.sqrt(200.0 * 100.0)),
    ('none', 100.0, 500.0, 100.0),
])
def test_mean_stress_formulas(aisi, method, sa, sm, expected):
    got = equivalent_amplitude(sa * MPA, sm * MPA, aisi, method)
    assert float(got) / MPA == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize('method', ['goodman', 'gerber'])
def test_mean_at_or_above_ultimate_is_static_failure(aisi, method):
    sn = SNCurve(aisi, method)
    sar = sn.equivalent_amplitude([0.0, 10 * MPA, 10 * MPA], [931 * MPA, 931 * MPA, 1e9])
    assert np.all(np.isinf(sar))
    assert sn.damage(np.array([[20 * MPA, 931 * MPA, 1.0]])) == math.inf


def test_morrow_limit_is_sigma_f(aisi):
    assert math.isinf(equivalent_amplitude(1 * MPA, 1240 * MPA, aisi, 'morrow'))
    assert math.isfinite(equivalent_amplitude(1 * MPA, 1000 * MPA, aisi, 'morrow'))


def test_swt_no_damage_when_max_stress_not_tensile(aisi):
    assert equivalent_amplitude(50 * MPA, -60 * MPA, aisi, 'swt',
                                compressive_mean_benefit=True) == 0.0


def test_compressive_means(aisi):
    sa, sm = 100 * MPA, -400 * MPA
    for method in ('goodman', 'gerber', 'morrow', 'swt'):
        # default: no credit for compression
        assert equivalent_amplitude(sa, sm, aisi, method) == pytest.approx(sa)
    assert equivalent_amplitude(sa, sm, aisi, 'goodman', True) == \
        pytest.approx(sa / (1 + 400 / 931))
    assert equivalent_amplitude(sa, sm, aisi, 'morrow', True) == \
        pytest.approx(sa / (1 + 400 / 1240))
    # Gerber's symmetric parabola would penalise compression: never applied
    assert equivalent_amplitude(sa, sm, aisi, 'gerber', True) == pytest.approx(sa)


def test_endurance_limit_and_haibach(aisi):
    Ne = 1e7
    se = 1240 * MPA * (2 * Ne) ** -0.07
    el = SNCurve(aisi, 'none', 'endurance_limit', Ne)
    hb = SNCurve(aisi, 'none', 'haibach', Ne)
    assert el.knee_amplitude == pytest.approx(se)
    assert el.cycles_to_failure(0.99 * se) == math.inf
    assert el.cycles_to_failure(1.01 * se) == pytest.approx(
        SNCurve(aisi, 'none').cycles_to_failure(1.01 * se))
    k = 1 / 0.07
    # Haibach: continuous at the knee, slope 2k - 1 below
    assert hb.cycles_to_failure(se * (1 - 1e-12)) == pytest.approx(Ne, rel=1e-9)
    assert hb.cycles_to_failure(0.5 * se) == pytest.approx(Ne * 0.5 ** -(2 * k - 1), rel=1e-12)


def test_user_yaml_material(tmp_path):
    f = tmp_path / 'steel.yaml'
    f.write_text('name: S355\nultimate_strength: 5.1e+8\nfatigue_strength_coefficient: '
                 '9.0e+8\nfatigue_strength_exponent: -0.09\n')
    m = load_material(str(f))
    assert isinstance(m, Material) and m.name == 'S355' and m.ultimate_strength == 5.1e8


def test_material_errors(tmp_path):
    f = tmp_path / 'bad.yaml'
    f.write_text('ultimate_strength: 5.1e+8\nfatigue_strength_exponent: -0.09\n')
    with pytest.raises(InputFileError, match='missing constant fatigue_strength_coefficient'):
        load_material(str(f))
    f.write_text('ultimate_strength: 5.1e+8\nfatigue_strength_coefficient: 9.0e+8\n'
                 'fatigue_strength_exponent: 0.09\n')
    with pytest.raises(InputFileError, match='must be < 0'):
        load_material(str(f))
    f.write_text('a: [1, 2\n')
    with pytest.raises(InputFileError, match='not valid YAML'):
        load_material(str(f))
    with pytest.raises(InputFileError, match='no such material file'):
        load_material(str(tmp_path / 'none.yaml'))
    with pytest.raises(ParameterError, match='bundled material'):
        load_material('unobtainium')
    with pytest.raises(ParameterError, match='mean_stress'):
        SNCurve(load_material(), 'soderberg')
