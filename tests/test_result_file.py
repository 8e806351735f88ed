"""The nodes' JSON documents: NaN and inf as null, numpy numbers as numbers, written whole."""

import json
import math

import numpy as np

from vbi_twin.protocol.result_file import finite, write_json


def test_non_finite_numbers_become_null_and_numpy_numbers_plain(tmp_path):
    doc = {'a': math.nan, 'b': [1.5, math.inf, np.float64(2.5), np.int64(3)],
           'c': (np.float64(-math.inf),), 'd': 'x'}
    assert finite(doc) == {'a': None, 'b': [1.5, None, 2.5, 3], 'c': [None], 'd': 'x'}
    path = tmp_path / 'sub' / 'result.json'
    write_json(str(path), doc)
    assert json.loads(path.read_text()) == finite(doc)
    assert [p.name for p in path.parent.iterdir()] == ['result.json']   # no temporary left
