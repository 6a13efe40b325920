"""Report plots readable: road PSD limited to the analysed band with the ISO 8608 class letters
apart, mount forces one panel per mount and axis, every axis labelled with a unit; the
``modes`` text lists every vehicle and mount mode.
"""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from msg_tools.blocks import Block
from suspension_fatigue import report
from suspension_fatigue.config import load_pipeline_params

THESIS = str(Path(__file__).resolve().parents[1] / 'config' / 'thesis_vehicle.yaml')


@pytest.fixture
def plt():
    return report._plt()


def _road_block(seconds=10.0):
    from suspension_fatigue.pipeline import road_blocks
    params = load_pipeline_params(None, [], duration=seconds)
    return Block.concatenate(list(road_blocks(params))), params


def _labelled(ax):
    return bool(ax.get_xlabel()) and bool(ax.get_ylabel()) and \
        '[' in ax.get_ylabel() and '[' in ax.get_xlabel()


def test_road_psd_in_band_with_class_labels_apart(plt):
    from suspension_sim.road import ISO8608_CLASSES
    road, params = _road_block()
    fig = report._road_figure(plt, road, params)
    try:
        time_ax, psd_ax = fig.axes
        section = params['road_profile']
        assert psd_ax.get_xlim() == pytest.approx((section['n_min'], section['n_max']))
        assert _labelled(time_ax) and _labelled(psd_ax)
        # every plotted PSD point lies in the band
        for line in psd_ax.get_lines():
            x = np.asarray(line.get_xdata())
            assert x.min() >= section['n_min'] * (1 - 1e-12)
            assert x.max() <= section['n_max'] * (1 + 1e-12)
        renderer = fig.canvas.get_renderer()
        labels = [t for t in psd_ax.texts if t.get_text() in ISO8608_CLASSES]
        assert sorted(t.get_text() for t in labels) == sorted(ISO8608_CLASSES)
        boxes = [t.get_window_extent(renderer) for t in labels]
        for a, b in itertools.combinations(boxes, 2):
            assert not a.overlaps(b)
        # in the order of the classes, A lowest
        ys = [t.get_position()[1] for t in sorted(labels, key=lambda t: t.get_text())]
        assert ys == sorted(ys)
    finally:
        plt.close(fig)


def test_road_without_constant_speed_has_no_empty_panel(plt):
    road, _ = _road_block(2.0)
    fig = report._road_figure(plt, road, None)
    try:
        assert len(fig.axes) == 1 and _labelled(fig.axes[0])
    finally:
        plt.close(fig)


def test_label_spreading_keeps_a_minimum_gap():
    y = report._spread([0.5, 0.51, 0.52, 0.99, 1.0, 0.1], 0.05)
    s = np.sort(y)
    assert np.all(np.diff(s) >= 0.05 - 1e-12) and s[-1] <= 1.0
    assert np.argsort(y).tolist() == np.argsort([0.5, 0.51, 0.52, 0.99, 1.0, 0.1],
                                                kind='stable').tolist()


def test_mount_forces_one_panel_per_mount_and_axis(plt):
    t = np.arange(500) * 1e-3
    mounts = ('fl', 'fr', 'rl', 'rr')
    cols = [t] + [np.sin(t * (i + 1)) for i in range(3 * len(mounts))]
    channels = ('t',) + tuple(f'f{a}_{m}' for m in mounts for a in 'xyz')
    fig = report._forces_figure(plt, Block(channels, np.column_stack(cols)))
    try:
        axes = [ax for ax in fig.axes]
        assert len(axes) == 3 * len(mounts)
        for ax in axes:
            assert len(ax.get_lines()) == 1            # one signal per panel
        titles = {ax.get_title() for ax in axes if ax.get_title()}
        assert titles == {f'mount {m}' for m in mounts}
        rows = np.asarray(axes).reshape(3, len(mounts))
        for i, a in enumerate('xyz'):
            assert rows[i, 0].get_ylabel() == f'f{a} [N]'
        assert all(ax.get_xlabel() == 't [s]' for ax in rows[2])
    finally:
        plt.close(fig)


def test_modes_text_lists_every_mode(capsys):
    import json

    from suspension_fatigue import cli
    assert cli.main(['modes', '--params', THESIS, '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {'model', 'modes', 'zero_eigenvalues'} <= set(doc)
    assert cli.main(['modes', '--params', THESIS]) == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    for i, m in enumerate(doc['modes'], 1):
        row = [ln for ln in lines if ln.split()[:1] == [str(i)] and m['label'] in ln and
               f"{m['frequency_hz']:.3f}" in ln]
        assert row and f"{m['damping_ratio']:.3f}" in row[0], (i, m['label'])
    comp = doc.get('component_modes') or []
    assert comp, 'the thesis params configure a component'
    assert f'component on its mounts: {len(comp)} modes' in text
    for m in comp:
        assert any(m['label'] in ln and f"{m['frequency_hz']:.3f}" in ln and
                   f"{m['damping_ratio']:.3f}" in ln for ln in lines), m['label']
    assert 'None' not in text
