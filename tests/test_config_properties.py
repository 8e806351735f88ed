"""
Property-based tests of the configuration parser (Hypothesis: random and shrunk inputs).

Whatever ``--set`` values and YAML documents hold, the parser returns a valid configuration or
raises :class:`ConfigError` naming the key (or the file): never another exception.
"""

import math
import string

from hypothesis import example, given, HealthCheck, settings, strategies as st
import pytest
import yaml

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.parameters import PARAMETERS, param_for
from vbi_twin.io.config_files import from_params, load_config, to_params
from vbi_twin.io.params_yaml import load_yaml, to_number

FLAT_KEYS = sorted(to_params(VbiConfig()))
SECTIONS = ('deck', 'slab', 'soil', 'profile', 'solver', 'vehicles')
PROPS = settings(max_examples=300, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow])
# A whole parameters document per example (up to five sections of five fields, each holding a
# nested value): one example checks dozens of fields, and drawing it costs ~50 times a scalar's.
DOCS = settings(PROPS, max_examples=80)

finite = st.floats(allow_nan=False, allow_infinity=False)
formats = st.sampled_from(['{!r}', '{:e}', '{:E}', '{:.3e}', '{:g}', '{:.17g}', '{:+e}'])


def number_texts():
    """Numbers written as a person or a program would: 1.2e8, 1.2E+08, -2.5e-03, 30, .5 ..."""
    return st.one_of(
        st.builds(lambda x, f: f.format(x), finite, formats),
        st.integers(-10 ** 12, 10 ** 12).map(str),
        st.integers(0, 10 ** 6).map(lambda i: f'.{i}'),
        st.integers(-99, 99).map(lambda e: f'1e{e}'))


def junk_texts():
    """Text that is YAML, broken YAML, or neither."""
    alphabet = string.printable + 'äéß\u00a0\ufeff'
    return st.one_of(
        st.text(alphabet, max_size=30),
        st.sampled_from(['', '~', 'null', 'true', 'no', '[]', '{}', '[1, 2, 3]', '{a: 1}',
                         '1_000', '0x1f', '1:30', '.inf', '-.inf', '.nan', '2020-01-01',
                         '[1e3, abc]', '{span: 1, span: 2}', '"30"', "'1e3'", '!!int 0x1f',
                         '!!float abc', '&a [*a]', '[' * 50, '- - - -', '"unterminated',
                         '!!python/object:os.system ls', '? [a]\n: 1', '*undefined']))


def set_keys():
    """Draw real configuration keys (as given and by vehicle index), near misses, nonsense."""
    real = st.sampled_from(FLAT_KEYS)
    by_index = real.filter(lambda k: k.startswith('vehicles.truck.')).map(
        lambda k: k.replace('vehicles.truck.', 'vehicles.0.'))
    sections = st.sampled_from(SECTIONS)
    mangled = st.builds(lambda s, t: f'{s}.{t}', sections,
                        st.text(string.ascii_letters + '._-0123456789', max_size=12))
    return st.one_of(real, by_index, sections, mangled,
                     st.text(string.printable.replace('=', ''), max_size=20))


def _named(message: str, key: str) -> bool:
    """Whether an error message names the key, its vehicle by name, or its section.field."""
    k = key.strip()
    candidates = {k, k.replace('vehicles.0.', 'vehicles.truck.')}
    for c in list(candidates):
        parts = c.split('.')
        candidates.add('.'.join(parts[:2]))
    candidates |= {repr(c) for c in candidates}            # keys that are not printable
    return any(c and c in message for c in candidates) or not k


@PROPS
@given(key=set_keys(), text=st.one_of(number_texts(), junk_texts()))
@example(key='soil.winkler', text='1.2e8')
@example(key='vehicles.hl9e.speed', text='20')
@example(key='vehicles.-1.speed', text='20')
@example(key='deck.modulus', text='1e308')
@example(key='solver.damping_ratios', text='[1e-2, abc]')
@example(key='vehicles.names', text='[[a]]')
@example(key='vehicles', text='3')
def test_set_value_gives_a_config_or_a_named_error(key, text):
    try:
        cfg = load_config(None, [f'{key}={text}'])
    except ConfigError as exc:
        assert _named(str(exc), key) or repr(f'{key}={text}') in str(exc), (key, text, exc)
        assert '\n' not in str(exc)
    else:
        assert isinstance(cfg, VbiConfig)


@PROPS
@given(x=finite, fmt=formats)
def test_every_written_float_is_that_number(x, fmt):
    text = fmt.format(x)
    value = to_number(text)
    assert isinstance(value, (int, float)) and not isinstance(value, bool)
    assert isinstance(value, float) or fmt in ('{:g}', '{:.17g}')   # which write 3.0 as 3
    assert value == float(text)
    assert load_yaml(text) == value
    assert load_yaml(f'[{text}, {text}]') == [value, value]


@PROPS
@given(i=st.integers(-10 ** 30, 10 ** 30))
def test_integers_stay_integers(i):
    assert load_yaml(str(i)) == i and isinstance(load_yaml(str(i)), int)
    assert load_yaml(f'{i}.0') == float(i)


@pytest.mark.parametrize('param', [p for p in PARAMETERS if p.kind == 'float'],
                         ids=lambda p: p.key)
@settings(max_examples=25, deadline=None)
@given(u=st.floats(0.0, 1.0), fmt=formats)
def test_any_in_range_value_is_taken_in_any_notation(param, u, fmt):
    lo = param.lo if param.lo is not None else -1e6
    hi = param.hi if param.hi is not None else 1e6
    if lo > 0 and hi / lo > 1e3:                  # log-uniform over wide ranges
        x = math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
    else:
        x = lo + u * (hi - lo)
    x = min(max(x, lo), hi)
    if (param.lo_open and x == param.lo) or (param.hi_open and x == param.hi):
        return
    text = fmt.format(x)
    key = param.key.replace('vehicle.', 'vehicles.0.')
    if key.startswith('axle.') or param.key in ('solver.patch_length', 'solver.dt'):
        return                           # need other keys set along (tested in the faults)
    extra = ['soil.mapping=direct'] if key == 'soil.winkler' else []
    try:
        cfg = load_config(None, [*extra, f'{key}={text}'])
    except ConfigError as exc:
        # a value inside its own range may still break a rule between keys: then it is named
        assert _named(str(exc), key) or 'profile.kind' in str(exc), str(exc)
        return
    assert isinstance(cfg, VbiConfig)
    flat = to_params(cfg)
    got = flat[key.replace('vehicles.0.', 'vehicles.truck.')]
    assert got == float(text)
    assert param_for(key.replace('vehicles.0.', 'vehicles.truck.')) is param


# --- whole YAML documents --------------------------------------------------------------

yaml_scalars = st.one_of(st.none(), st.booleans(), finite, st.integers(-10 ** 9, 10 ** 9),
                         st.text(max_size=10), number_texts())
yaml_values = st.recursive(yaml_scalars,
                           lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                   st.dictionaries(st.text(max_size=8), inner,
                                                                   max_size=4)),
                           max_leaves=12)


def section_docs():
    """Params documents with real section keys and fields holding random values."""
    field = st.sampled_from(sorted({k.split('.')[1] for k in FLAT_KEYS
                                    if not k.startswith('vehicles.')} | {'spam'}))
    section = st.dictionaries(field, yaml_values, max_size=5)
    vehicles = st.fixed_dictionaries({'names': st.one_of(st.just(['t']), yaml_values),
                                      't': st.dictionaries(
                                          st.sampled_from(['preset', 'speed', 'direction',
                                                           'entry_time', 'axles', 'name']),
                                          yaml_values, max_size=4)})
    body = st.fixed_dictionaries({}, optional={s: section for s in SECTIONS[:-1]}
                                 | {'vehicles': vehicles})
    return st.one_of(body.map(lambda b: {'/**': {'ros__parameters': b}}), yaml_values)


@DOCS
@given(doc=section_docs())
def test_yaml_document_gives_a_config_or_a_named_error(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp('docs') / 'doc.yaml'
    path.write_text(yaml.safe_dump(doc, allow_unicode=True))
    try:
        cfg = load_config(path)
    except ConfigError as exc:
        msg = str(exc)
        assert '\n' not in msg
        assert str(path) in msg or any(s in msg for s in SECTIONS) or '(top level)' in msg, msg
    else:
        assert isinstance(cfg, VbiConfig)


@PROPS
@given(raw=st.one_of(st.binary(max_size=200),
                     st.text(max_size=200).map(lambda t: t.encode('utf-8')),
                     st.builds(lambda a, b: a + b, st.sampled_from([b'\xef\xbb\xbf', b'']),
                               st.text(string.printable, max_size=200).map(str.encode))))
def test_any_file_bytes_give_a_config_or_a_config_error(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp('raw') / 'raw.yaml'
    path.write_bytes(raw)
    try:
        load_config(path)
    except ConfigError:
        pass


ros_values = st.one_of(st.booleans(), finite, st.integers(-2 ** 63, 2 ** 63 - 1),
                       st.text(max_size=8), st.lists(finite, max_size=3),
                       st.lists(st.integers(-5, 5), max_size=3), st.lists(st.text(max_size=3),
                                                                          max_size=3))


@PROPS
@given(flat=st.dictionaries(st.one_of(st.sampled_from(FLAT_KEYS), set_keys(),
                                      st.sampled_from(FLAT_KEYS).map(lambda k: k + '.x')),
                            ros_values, max_size=6))
@example(flat={'deck.span': 3.0, 'deck.span.x': 1.0})
def test_ros_parameters_give_a_config_or_a_config_error(flat):
    """What a node reads from its parameters (typed ROS values under any names)."""
    try:
        cfg = from_params(flat)
    except ConfigError as exc:
        assert '\n' not in str(exc)
    else:
        assert isinstance(cfg, VbiConfig)
