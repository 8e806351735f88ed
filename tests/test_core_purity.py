"""
The numerical core stays pure: no middleware, recording or plotting imports.

vbi_twin.core must run (and be tested) without ROS 2, rerun, MCAP or matplotlib. A static check
parses every module of the core, and a run-time check imports the whole core in a fresh
interpreter and looks at what ended up in sys.modules.
"""

import ast
import json
import os
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / 'vbi_twin' / 'core'

FORBIDDEN = frozenset({
    'rclpy', 'rerun', 'mcap', 'mcap_ros2', 'matplotlib', 'rosbags',
    'std_msgs', 'sensor_msgs', 'geometry_msgs', 'rosgraph_msgs', 'diagnostic_msgs',
    'visualization_msgs', 'builtin_interfaces',
})

_IMPORT_FUNCTIONS = frozenset({'import_module', '__import__'})


def _top(module_name):
    return module_name.split('.')[0]


def forbidden_imports(source, filename='<source>'):
    """Return (line, module) for every forbidden import in the source, nested ones included."""
    found = []
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            names = [node.module] if node.level == 0 and node.module else []
        elif isinstance(node, ast.Call):
            func = node.func
            func_name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
            first = node.args[0] if node.args else None
            is_name = isinstance(first, ast.Constant) and isinstance(first.value, str)
            names = [first.value] if func_name in _IMPORT_FUNCTIONS and is_name else []
        else:
            continue
        found.extend((node.lineno, name) for name in names if _top(name) in FORBIDDEN)
    return found


def test_checker_catches_forbidden_imports():
    source = '\n'.join([
        'import numpy as np',
        'import rclpy',
        'from std_msgs.msg import Float64',
        'from . import errors',
        'def f():',
        '    import matplotlib.pyplot as plt',
        '    return importlib.import_module("rerun")',
        'try:',
        '    from mcap_ros2.writer import Writer',
        'except ImportError:',
        '    pass',
    ])
    assert sorted(forbidden_imports(source)) == [
        (2, 'rclpy'), (3, 'std_msgs.msg'), (6, 'matplotlib.pyplot'), (7, 'rerun'),
        (9, 'mcap_ros2.writer')]


def test_core_sources_import_nothing_forbidden():
    files = sorted(CORE.rglob('*.py'))
    assert files, 'no Python files under ' + str(CORE)
    offenders = []
    for path in files:
        source = path.read_text(encoding='utf-8')
        if not any(name in source for name in FORBIDDEN):
            continue                # names no forbidden module: nothing to parse
        for line, name in forbidden_imports(source, str(path)):
            offenders.append('{}:{}: imports {}'.format(path.relative_to(ROOT), line, name))
    assert not offenders, 'vbi_twin/core must stay pure:\n' + '\n'.join(offenders)


_PROBE = '''
import importlib, json, pkgutil, sys
import vbi_twin.core as core
for info in pkgutil.walk_packages(core.__path__, core.__name__ + '.'):
    importlib.import_module(info.name)
print(json.dumps(sorted(name for name in sys.modules if name.split('.')[0] in {forbidden})))
'''


def test_importing_core_loads_no_middleware():
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    probe = _PROBE.format(forbidden=sorted(FORBIDDEN))
    result = subprocess.run(
        [sys.executable, '-c', probe], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=600, check=False)
    assert result.returncode == 0, 'importing vbi_twin.core failed:\n' + result.stderr
    loaded = json.loads(result.stdout.strip().splitlines()[-1])
    assert loaded == [], 'importing vbi_twin.core loaded ' + ', '.join(loaded)
