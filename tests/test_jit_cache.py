"""The compiled kernels' cache follows every kernel source (numba's own follows one file)."""

import shutil

from vbi_twin.core import jit


def _tree(tmp_path):
    root = tmp_path / 'core'
    (root / 'kernels').mkdir(parents=True)
    (root / 'kernels' / 'loop.py').write_text('@kernel\ndef loop(x):\n    return step(x)\n')
    (root / 'kernels' / 'step.py').write_text('@kernel\ndef step(x):\n    return x + 1\n')
    (root / 'plain.py').write_text('def f():\n    return 1\n')
    return root


def test_a_changed_callee_changes_the_cache_directory(tmp_path):
    root = _tree(tmp_path)
    before = jit.kernel_sources_digest(root)
    assert before == jit.kernel_sources_digest(root)
    (root / 'plain.py').write_text('def f():\n    return 2\n')      # no kernel: same cache
    assert jit.kernel_sources_digest(root) == before
    (root / 'kernels' / 'step.py').write_text('@kernel\ndef step(x):\n    return x + 2\n')
    assert jit.kernel_sources_digest(root) != before


def test_a_changed_numba_extension_changes_the_cache_directory(tmp_path):
    """An ``@intrinsic`` compiled into the kernels is part of their source."""
    root = _tree(tmp_path)
    (root / 'kernels' / 'view.py').write_text('@intrinsic\ndef view(ctx, a):\n    return 1\n')
    before = jit.kernel_sources_digest(root)
    (root / 'kernels' / 'view.py').write_text('@intrinsic\ndef view(ctx, a):\n    return 2\n')
    assert jit.kernel_sources_digest(root) != before


def test_a_moved_kernel_file_changes_the_digest(tmp_path):
    root = _tree(tmp_path)
    before = jit.kernel_sources_digest(root)
    shutil.move(str(root / 'kernels' / 'step.py'), str(root / 'step.py'))
    assert jit.kernel_sources_digest(root) != before


def test_the_cache_lives_under_numba_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path / 'nc'))
    path = jit.cache_dir()
    assert path == str(tmp_path / 'nc' / jit.kernel_sources_digest())
    monkeypatch.delenv('NUMBA_CACHE_DIR')
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'xdg'))
    assert jit.cache_dir().startswith(str(tmp_path / 'xdg' / 'vbi_twin' / 'numba'))
