"""
The tier lists of tests/conftest.py name test files and functions that exist.

A renamed or deleted integration test would otherwise fall silently into the unit tier.
"""

import ast
from pathlib import Path

from conftest import INTEGRATION_FILES, INTEGRATION_TESTS, tier_of

TESTS = Path(__file__).resolve().parent


def _functions(path):
    tree = ast.parse(path.read_text())
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}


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
