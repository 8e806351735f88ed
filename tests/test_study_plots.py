"""
The study figures are drawn without pyplot: the process keeps its matplotlib backend.

A fresh interpreter draws the speed figure of a small synthetic run; afterwards
``matplotlib.pyplot`` must not be imported and the backend must be the one the process had, and
the PNG must be a picture of the requested size (120 dpi).
"""

import json
import os
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]

PROBE = r'''
import json, sys
from pathlib import Path
from types import SimpleNamespace
import matplotlib
before = matplotlib.get_backend()
from vbi_twin.study import plots
rows = [{'variant': var, 'value': v, 'impact_factor': 1.0 + 1e-3 * v + d,
         'impact_factor_moment': 1.0 + 8e-4 * v + d}
        for var, d in (('a', 0.0), ('b', 0.01)) for v in (20.0, 60.0, 100.0, 140.0)]
plan = SimpleNamespace(variants=[SimpleNamespace(name='a'), SimpleNamespace(name='b')],
                       spec=SimpleNamespace(label='V (km/h)', title='speed'))
path = plots.plot_speed(SimpleNamespace(rows=rows, plan=plan), Path(sys.argv[1]),
                        [(36.0, 1.1003, 'ref')])
print(json.dumps({'path': str(path), 'pyplot': 'matplotlib.pyplot' in sys.modules,
                  'before': before, 'after': matplotlib.get_backend()}))
'''


def test_speed_figure_leaves_pyplot_and_the_backend_alone(tmp_path):
    env = {**os.environ, 'PYTHONPATH': str(ROOT), 'MPLBACKEND': 'svg'}
    r = subprocess.run([sys.executable, '-c', PROBE, str(tmp_path)], env=env, cwd=ROOT,
                       capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.splitlines()[-1])
    assert res['pyplot'] is False
    assert res['before'] == res['after'] == 'svg'
    png = Path(res['path']).read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n'
    width, height = int.from_bytes(png[16:20], 'big'), int.from_bytes(png[20:24], 'big')
    assert (width, height) == (10 * 120, 5 * 120)       # figsize (10, 5) in at 120 dpi
