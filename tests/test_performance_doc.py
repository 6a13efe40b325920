"""docs/performance.md is the output of bench/report.py (issue 15 item 8); no bench is run."""
import importlib.util
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _report():
    spec = importlib.util.spec_from_file_location('bench_report', ROOT / 'bench' / 'report.py')
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault('bench_report', mod)     # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return sys.modules['bench_report']


def test_doc_matches_the_generator():
    """Every bench script of bench/ has its section and every registered figure its row."""
    report = _report()
    problems = report.check((ROOT / 'docs' / 'performance.md').read_text())
    assert problems == [], 'docs/performance.md: ' + '; '.join(problems) + \
        ' (regenerate it: python bench/report.py)'


def test_check_names_what_is_missing(tmp_path):
    report = _report()
    baseline = report.load_baseline()
    machine = {'cpu': 'test', 'cores': 2, 'load_average_start': [0.1, 0.1, 0.1]}
    results = {'rainflow': {'ratio': 20.0, 'ratio_blocks': 12.0, 'ratio_bank_blocks': 4.0,
                            'same_cycles': True}}
    doc = report.render(results, machine, baseline) + 'notes\n'
    assert report.check(doc) == []
    assert report.notes_of(doc) == 'notes\n'
    assert '| `RainflowBank`, 10^4-sample blocks (what the stage uses) | 4x |' in doc
    assert '**not met**' in doc                   # 4x against the floor of 5x
    section = doc[doc.index('### `bench/sim.py`'):doc.index('### `bench/study.py`')]
    assert any('bench/sim.py has no section' in p
               for p in report.check(doc.replace(section, '')))
    # A new bench script without a section in the doc is reported.
    bench = tmp_path / 'bench'
    bench.mkdir()
    for p in (ROOT / 'bench').glob('*.py'):
        (bench / p.name).write_text('')
    (bench / 'newbench.py').write_text('')
    assert any('bench/newbench.py has no section' in p for p in report.check(doc, bench))


def test_baseline_figures_are_registered():
    """Every "before" figure of bench/baseline.json is a figure the doc shows."""
    report = _report()
    keys = {b.name: {f.key for f in b.figures} for b in report.BENCHES}
    data = json.loads((ROOT / 'bench' / 'baseline.json').read_text())
    for tree in data['trees']:
        assert tree['label'] and tree['provenance']
        for name, bench in tree['benches'].items():
            flat = []
            for k, v in bench['figures'].items():
                flat += [f'{k}.{kk}' for kk in v] if isinstance(v, dict) else [k]
            assert set(flat) <= keys[name], (tree['label'], name, set(flat) - keys[name])
