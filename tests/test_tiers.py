"""
The tier lists of tests/conftest.py name test files and functions that exist.

A renamed or deleted integration test would otherwise fall silently into the unit tier.
"""

import ast
import functools
from pathlib import Path

from conftest import INTEGRATION_FILES, INTEGRATION_TESTS, tier_of

TESTS = Path(__file__).resolve().parent


@functools.lru_cache(maxsize=None)
def _tree(path):
    """Return the parsed module at ``path`` (parsed once per test session)."""
    return ast.parse(path.read_text())


def _functions(path):
    return {n.name for n in ast.walk(_tree(path)) if isinstance(n, ast.FunctionDef)}


def test_listed_integration_files_exist():
    missing = sorted(n for n in INTEGRATION_FILES if not (TESTS / n).is_file())
    assert not missing, f'INTEGRATION_FILES names files that do not exist: {missing}'


def test_listed_integration_tests_exist():
    missing = []
    for entry in sorted(INTEGRATION_TESTS):
        name, function = entry.split('::')
        path = TESTS / name
        if name in INTEGRATION_FILES or not path.is_file() \
                or function not in _functions(path):
            missing.append(entry)
    assert not missing, f'INTEGRATION_TESTS entries with no such test (or a listed file): ' \
                        f'{missing}'


class _Item:
    """The parts of a pytest item that tier_of reads."""

    def __init__(self, path, name, markers=()):
        self.path = Path(path)
        self.name = self.originalname = name
        self.nodeid = f'{self.path.name}::{name}'
        self._markers = [type('Mark', (), {'name': m})() for m in markers]

    def iter_markers(self):
        return iter(self._markers)


def test_tier_of_lists_markers_and_the_unit_default():
    assert tier_of(_Item(TESTS / 'test_new_feature.py', 'test_x')) == 'unit'
    listed_file = sorted(INTEGRATION_FILES)[0]
    assert tier_of(_Item(TESTS / listed_file, 'test_x')) == 'integration'
    name, function = sorted(INTEGRATION_TESTS)[0].split('::')
    assert tier_of(_Item(TESTS / name, function)) == 'integration'
    assert tier_of(_Item(TESTS / name, function + '_other')) == 'unit'
    assert tier_of(_Item(TESTS / 'test_new_feature.py', 'test_x', ['integration'])) \
        == 'integration'


def _recipe(makefile, target):
    """Return the recipe lines of ``target`` in the Makefile text."""
    lines = makefile.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f'{target}:'))
    recipe = []
    for line in lines[start + 1:]:
        if not line.startswith('\t'):
            break
        recipe.append(line.strip())
    return ' '.join(recipe)


def test_make_test_runs_both_tiers_and_test_fast_the_unit_tier():
    makefile = (TESTS.parent / 'Makefile').read_text()
    unit = next(line.split(':=', 1)[1] for line in makefile.splitlines()
                if line.startswith('UNIT :='))
    assert '-m unit' in unit and '--dist loadfile' in unit
    fast = _recipe(makefile, 'test-fast')
    assert '$(UNIT)' in fast and 'integration' not in fast
    both = _recipe(makefile, 'test')
    assert both.index('$(UNIT)') < both.index('-m integration')


#: Names whose use in a test (or in a helper of its file it calls) starts a child process.
_SPAWNS = frozenset({'subprocess', 'ProcessPoolExecutor', 'multiprocessing', 'LocalCluster'})

#: Unit tests whose child process takes milliseconds (``file::function``: why).
_CHEAP_CHILDREN = {
    'test_launch_faults.py::'
    'test_run_dirs_of_launchers_that_are_gone_are_removed_at_the_next_start':
        '/bin/true, for the pid of a process that is gone',
}


def _used_names(tree):
    """
    Map each function name to the names and attribute names used in its body.

    One pass over the tree; a nested function's names count for the functions around it too,
    and the names of two functions of one name are pooled.
    """
    used = {}

    def visit(node):
        names = set()
        if isinstance(node, ast.Name):
            names.add(node.id)
        elif isinstance(node, ast.Attribute):
            names.add(node.attr)
        for child in ast.iter_child_nodes(node):
            names |= visit(child)
        if isinstance(node, ast.FunctionDef):
            used.setdefault(node.name, set()).update(names)
        return names

    visit(tree)
    return used


def _spawning_tests(path):
    """Return the test functions of ``path`` that start a child process, directly or not."""
    if not any(name in path.read_text() for name in _SPAWNS):
        return []                   # none of the names: nothing to parse
    used = _used_names(_tree(path))
    spawning = {name for name, u in used.items() if u & _SPAWNS}
    grown = True
    while grown:                    # helpers calling helpers that spawn
        more = {name for name, u in used.items() if u & spawning} - spawning
        spawning |= more
        grown = bool(more)
    return sorted(name for name in spawning if name.startswith('test_'))


def test_unit_tests_start_no_child_process():
    """Every test that runs a child process (the CLI, Python, Node.js, a pool) is integration."""
    offenders = []
    for path in sorted(TESTS.glob('test_*.py')):
        if path.name in INTEGRATION_FILES:
            continue
        for function in _spawning_tests(path):
            entry = f'{path.name}::{function}'
            if tier_of(_Item(path, function, _marks(path, function))) == 'unit' \
                    and entry not in _CHEAP_CHILDREN:
                offenders.append(entry)
    assert not offenders, f'unit tests that start child processes: {offenders}'


def _marks(path, function):
    """Return the tier markers written on ``function`` or on its whole module."""
    tree = _tree(path)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, 'id', '') == 'pytestmark'
                                                for t in node.targets):
            found += [m for m in ('unit', 'integration') if m in ast.unparse(node.value)]
        if isinstance(node, ast.FunctionDef) and node.name == function:
            found += [m for d in node.decorator_list for m in ('unit', 'integration')
                      if ast.unparse(d) == f'pytest.mark.{m}']
    return found


def test_the_child_process_check_sees_helpers():
    source = ('import subprocess\n'
              'def _run():\n    return subprocess.run(["true"])\n'
              'def _twice():\n    return _run(), _run()\n'
              'def test_direct():\n    subprocess.run(["true"])\n'
              'def test_helper():\n    _twice()\n'
              'def test_none():\n    assert 1\n')
    path = TESTS / '__tier_probe__.py'
    try:
        path.write_text(source)
        assert _spawning_tests(path) == ['test_direct', 'test_helper']
    finally:
        path.unlink()
