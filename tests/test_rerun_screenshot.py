"""
A headless screenshot of the native rerun viewer shows the plotted data, not a blank frame.

Runs ``benchmarks/screenshot_viewer.py`` (the driver behind ``benchmarks/screenshot_viewer.sh``
and the README image) on a short crossing, in a network namespace of its own.  Needs Mesa's
software Vulkan driver (Debian ``mesa-vulkan-drivers libvulkan1``; the shell script installs
them) and ``unshare -n``; skipped with the reason otherwise.
"""

import ctypes.util
import glob
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.io.rerun_sink import view_result

ROOT = Path(__file__).resolve().parents[1]


def _skip_reason():
    if not sys.platform.startswith('linux'):
        return 'Linux only'
    if not glob.glob('/usr/share/vulkan/icd.d/lvp_icd*.json') or \
            ctypes.util.find_library('vulkan') is None:
        return ('no software Vulkan driver: apt-get install mesa-vulkan-drivers libvulkan1 '
                '(benchmarks/screenshot_viewer.sh does it)')
    if shutil.which('unshare') is None or subprocess.run(
            ['unshare', '-n', 'true'], capture_output=True, timeout=10).returncode != 0:
        return 'needs `unshare -n` (root) to keep the viewer off the network'
    return None


@pytest.mark.skipif(_skip_reason() is not None, reason=str(_skip_reason()))
def test_headless_viewer_screenshot_shows_the_data(tmp_path):
    cfg = with_overrides(VbiConfig(), {'deck.n_elements': 10, 'slab.n_elements': 4,
                                       'solver.free_vibration': 0.2})
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=1)
    rrd = tmp_path / 'shot.rrd'
    sink, _ = view_result(res, model, rrd=rrd)
    sink.close()
    t_peak = res.summary()['t_deck_midspan_min_s']
    png = tmp_path / 'shot.png'
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / 'cfg'),
               XDG_DATA_HOME=str(tmp_path / 'data'),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    r = subprocess.run(
        ['timeout', '-k', '5', '150', 'unshare', '-n', 'bash', '-c',
         'ip link set lo up && exec "$@"', '_', sys.executable,
         str(ROOT / 'benchmarks' / 'screenshot_viewer.py'), '--rrd', str(rrd), '--out',
         str(png), '--time', str(t_peak), '--log', str(tmp_path / 'viewer.log')],
        capture_output=True, text=True, timeout=180, env=env, check=False)
    assert png.is_file(), r.stderr[-3000:]
    stats = json.loads(r.stdout.strip().splitlines()[-1])
    print(stats)
    assert stats['size'] == [1280, 720]
    assert stats['std'] > 30.0  # not a uniform frame
    assert stats['deck_pixels'] > 300 and stats['deck_row_span'] > 10, stats
    assert min(stats['axle_pixels']) > 30, stats
    assert stats['series_running_pixels'] > 100 and stats['series_limit_pixels'] > 30, stats
    assert stats['ok'] and r.returncode == 0
    # the check itself: the same frame without the plotted data must fail
    import importlib.util

    import matplotlib.image as mpimg
    import numpy as np
    spec = importlib.util.spec_from_file_location(
        'screenshot_viewer', ROOT / 'benchmarks' / 'screenshot_viewer.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    img = (mpimg.imread(str(png))[..., :3] * 255).astype(np.uint8)
    top, bottom = stats['shape_view_rows']
    blank = img.copy()
    blank[top:bottom + 1] = 255
    blank[bottom + 1:] = 20
    mpimg.imsave(str(tmp_path / 'blank.png'), blank)
    assert not mod.check_screenshot(tmp_path / 'blank.png')['ok']
