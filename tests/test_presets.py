"""The bundled presets and the materials they need (docs/presets.md).

References not written here: the S-N values come from the standards' own formulas
(EN 1993-1-9 sec. 7 / Fig. 7.1: N = 2e6 (Delta_sigma_C / Delta_sigma)^3 to N_D = 5e6,
m = 5 to the cut-off N_L = 1e8, Delta_sigma_D = (2/5)^(1/3) Delta_sigma_C, Delta_sigma_L =
(5/100)^(1/5) Delta_sigma_D; IIW 2016: knee at 1e7 cycles) written in stress RANGES, while
the project's curve is in amplitudes; and from the published constants (Dowling, Table 14.1).
"""
import math
from pathlib import Path

import numpy as np
import pytest

from fatigue_node.materials import bundled_materials, load_material
from fatigue_node.sn import SNCurve

MPA = 1e6
REPO = Path(__file__).resolve().parents[1]
PRESET = REPO / 'config' / 'light_truck_battery_box.yaml'

# EN 1993-1-9, detail category 71 (= IIW FAT 71), stress ranges [Pa].
DS_C = 71.0 * MPA
DS_D = (2.0 / 5.0) ** (1.0 / 3.0) * DS_C          # constant-amplitude limit at 5e6
DS_L = (5.0 / 100.0) ** (1.0 / 5.0) * DS_D        # cut-off at 1e8


def ec3_cycles(ds):
    """EN 1993-1-9 Fig. 7.1 life of a stress range ``ds`` [Pa] (above the cut-off)."""
    if ds >= DS_D:
        return 2e6 * (DS_C / ds) ** 3
    return 5e6 * (DS_D / ds) ** 5


@pytest.fixture(scope='module')
def fat71():
    return load_material('WELD_FAT71')


def test_fat71_is_bundled_with_its_source(fat71):
    assert 'WELD_FAT71' in bundled_materials()
    assert fat71.fatigue_strength_exponent == pytest.approx(-1.0 / 3.0, rel=1e-15)
    assert 'EN 1993-1-9' in fat71.description and 'IIW' in fat71.description


def test_fat71_range_of_71_mpa_is_amplitude_35_5_at_2e6_cycles(fat71):
    sn = SNCurve(fat71, mean_stress='none', extension='none')
    # FAT 71 is a RANGE of 71 MPa at 2e6 cycles: the project's amplitude is 35.5 MPa.
    assert sn.cycles_to_failure(35.5 * MPA) == pytest.approx(2e6, rel=1e-12)
    assert sn.cycles_to_failure(71.0 * MPA) == pytest.approx(2e6 / 8.0, rel=1e-12)
    # slope m = 3 in ranges: N = 2e6 (71 / ds)^3
    for ds in (60.0, 100.0, 200.0):
        assert sn.cycles_to_failure(ds / 2 * MPA) == pytest.approx(
            2e6 * (71.0 / ds) ** 3, rel=1e-12)


def test_fat71_with_ec3_knee_is_eurocode_3_above_the_cut_off(fat71):
    sn = SNCurve(fat71, mean_stress='none', extension='haibach', knee_cycles=5e6)
    assert 2.0 * sn.knee_amplitude == pytest.approx(DS_D, rel=1e-12)
    assert DS_D / MPA == pytest.approx(52.3, abs=0.05)      # EN 1993-1-9 Table 8.1 value
    assert DS_L / MPA == pytest.approx(28.7, abs=0.05)
    for ds in (150.0, 71.0, DS_D / MPA * 1.0001, DS_D / MPA * 0.9999, 40.0, DS_L / MPA):
        assert sn.cycles_to_failure(0.5 * ds * MPA) == pytest.approx(
            ec3_cycles(ds * MPA), rel=1e-9), ds
    assert sn.cycles_to_failure(0.5 * DS_L) == pytest.approx(1e8, rel=1e-9)
    # Below the cut-off EC3 gives no damage; the project keeps m = 5 (conservative).
    below = 0.5 * 0.5 * DS_L
    assert sn.cycles_to_failure(below) == pytest.approx(1e8 * 2.0 ** 5, rel=1e-9)


def test_fat71_cycle_damage_from_ranges_matches_the_standard(fat71):
    """The rainflow cycle arrays hold RANGES: the stage's damage path (C kernel or numpy)
    must give sum(count / N_EC3(range)).
    """
    sn = SNCurve(fat71, mean_stress='none', extension='haibach', knee_cycles=5e6)
    ranges = np.array([120.0, 71.0, 52.0, 40.0, 30.0]) * MPA
    counts = np.array([1.0, 0.5, 1.0, 1.0, 0.5])
    means = np.array([10.0, -20.0, 0.0, 300.0, 5.0]) * MPA     # no effect with 'none'
    cycles = np.column_stack([ranges, means, counts])
    expected = sum(c / ec3_cycles(r) for r, c in zip(ranges, counts))
    assert sn.damage(cycles) == pytest.approx(expected, rel=1e-12)


def test_fat71_with_iiw_knee(fat71):
    sn = SNCurve(fat71, mean_stress='none', extension='haibach', knee_cycles=1e7)
    # IIW: knee at 1e7 cycles, Delta_sigma = 71 (2e6/1e7)^(1/3) = 41.5 MPa
    assert 2.0 * sn.knee_amplitude / MPA == pytest.approx(71.0 * 0.2 ** (1.0 / 3.0), rel=1e-12)
    assert sn.cycles_to_failure(0.5 * 30.0 * MPA) == pytest.approx(
        1e7 * (71.0 * 0.2 ** (1.0 / 3.0) / 30.0) ** 5, rel=1e-9)


def test_aa2024_t351_constants_and_no_endurance_limit():
    al = load_material('AA2024-T351')
    # Dowling, Mechanical Behavior of Materials, 4th ed., Table 14.1
    assert al.ultimate_strength == 469.0 * MPA
    assert al.fatigue_strength_coefficient == 927.0 * MPA
    assert al.fatigue_strength_exponent == -0.113
    assert al.youngs_modulus == 73.1e9
    assert al.fatigue_ductility_coefficient == 0.409
    assert al.fatigue_ductility_exponent == -0.713
    assert 'Dowling' in al.description
    sn = SNCurve(al, mean_stress='none', extension='none')
    # Basquin in reversals: sigma_a = 927 MPa (2N)^-0.113; at 1e7 cycles about 139 MPa
    sa = 927.0 * MPA * (2e7) ** -0.113
    assert sa / MPA == pytest.approx(138.7, abs=0.1)
    assert sn.cycles_to_failure(sa) == pytest.approx(1e7, rel=1e-12)
    # no true endurance limit: life keeps growing as a power law below any "knee"
    assert sn.cycles_to_failure(0.5 * sa) == pytest.approx(1e7 * 2.0 ** (1 / 0.113), rel=1e-9)


@pytest.fixture(scope='module')
def preset_runs():
    """A 15 s offline run of the preset at the four locations (one stress model)."""
    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.pipeline import OfflinePipeline, road_blocks
    out = {}
    model = None
    for loc in ('corner', 'front', 'cg', 'center'):
        params = load_pipeline_params(str(PRESET), duration=15.0, location=loc)
        pipe = OfflinePipeline(params, stress_model=model)
        model = pipe.stress_model
        out[loc] = (params, pipe.run(road_blocks(params)).summary)
    return out


def test_preset_is_the_documented_case(preset_runs):
    params, _ = preset_runs['cg']
    assert params['fatigue']['material'] == 'WELD_FAT71'
    assert params['fatigue']['sn_extension'] == 'haibach'
    assert params['fatigue']['knee_cycles'] == 5e6
    assert params['fatigue']['mean_stress'] == 'none'
    assert params['road_profile']['road_class'] == 'D'
    assert params['road_profile']['speed_kmh'] == 60.0
    mf = params['mount_force']
    assert mf['component_mass'] == 15.0
    # the effective density carries the payload: mass = density x tray volume
    lx, ly = mf['component_footprint']
    assert mf['component_density'] * lx * ly * mf['component_thickness'] == pytest.approx(
        15.0, rel=1e-5)


@pytest.mark.parametrize('loc', ['corner', 'front', 'cg', 'center'])
def test_preset_lives_are_finite_and_in_the_documented_range(preset_runs, loc):
    _, s = preset_runs[loc]
    life = s['min_life_hours']
    assert math.isfinite(life) and life > 0
    # docs/presets.md: 60 s runs give 3e3 h (corner) ... 1.3e5 h (cg, center); 15 s records
    # of seeds 1-3 scatter within a factor 3 of those. Broad documented band:
    assert 300.0 < life < 2e6, life
    assert s['static_failure'] == []
    # the plate's first mode stays above 3 x the loading band (quasi-static stresses valid)
    qs = s['quasi_static_check']
    assert qs['natural_frequency_hz'] == pytest.approx(39.2, abs=0.5)
    assert qs['natural_frequency_hz'] > 3 * qs['stress_band_upper_hz']


def test_preset_placement_matters(preset_runs):
    life = {loc: s['min_life_hours'] for loc, (_, s) in preset_runs.items()}
    assert life['corner'] < life['front'] < life['cg']
    assert life['cg'] / life['corner'] > 10.0
