"""
The twin's topic names and QoS offers have one home, :mod:`vbi_twin.topics`.

The nodes' rclpy profiles are built from its specs, and a session written in the nodes' layout
(:func:`~vbi_twin.io.resimulate.write_twin_session`) offers each topic with the QoS the node
that publishes it offers (read back from the file's channel metadata).
"""

import yaml

from vbi_twin import qos, topics as T
from vbi_twin.qos import OFFERED_QOS
from vbi_twin.core.config import VbiConfig, with_overrides
from vbi_twin.core.model import build_model
from vbi_twin.core.simulate import simulate
from vbi_twin.io.mcap_rosbag2 import Recording
from vbi_twin.io.resimulate import write_twin_session


def _policies(profile):
    """Return the four policies of an rclpy profile, by their rmw names."""
    return (profile.history.name.lower(), profile.depth, profile.reliability.name.lower(),
            profile.durability.name.lower())


def test_node_profiles_are_the_specs():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    from vbi_twin.nodes import messages as m
    assert _policies(m.STEP_QOS) == ('keep_all', 1, 'reliable', 'volatile')
    assert m.EXCHANGE_QOS.history == HistoryPolicy.KEEP_LAST and m.EXCHANGE_QOS.depth == 1000
    assert m.ALIVE_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
    assert m.DIAG_QOS.durability == DurabilityPolicy.VOLATILE and m.DIAG_QOS.depth == 100
    for name in ('STEP_QOS', 'EXCHANGE_QOS', 'SLOW_QOS', 'DIAG_QOS', 'ALIVE_QOS', 'CLOCK_QOS'):
        spec = getattr(qos, name)
        assert _policies(getattr(m, name)) == (spec.history, spec.depth, spec.reliability,
                                               spec.durability), name
    assert m.AXLES == T.AXLES == '/vbi/axles' and m.MALFORMED == T.MALFORMED == 'malformed'


def test_twin_session_offers_the_nodes_qos(tmp_path):
    cfg = with_overrides(VbiConfig(), {'deck.n_elements': 6, 'slab.n_elements': 2,
                                       'solver.free_vibration': 0.0})
    model = build_model(cfg)
    res = simulate(cfg, model, snapshot_every=1)
    out = tmp_path / 'twin.mcap'
    write_twin_session(out, model, res)
    topics = Recording(out).topics
    for name in (T.CLOCK, T.AXLES, T.AXLES_NEXT, T.SURFACE, T.MIDSPAN, T.DIAGNOSTICS):
        (offer,) = yaml.safe_load(topics[name].offered_qos_profiles)
        spec = OFFERED_QOS[name]
        assert (offer['history'], offer['depth'], offer['reliability'],
                offer['durability']) == (spec.history, spec.depth, spec.reliability,
                                         spec.durability), name
    # what the bridge and truck nodes offer (vbi_twin.nodes: bridge_node, truck_node)
    (clock,) = yaml.safe_load(topics[T.CLOCK].offered_qos_profiles)
    assert clock['history'] == 'keep_all' and clock['reliability'] == 'reliable'
    (surface,) = yaml.safe_load(topics[T.SURFACE].offered_qos_profiles)
    assert surface['depth'] == 1000
    (ahead,) = yaml.safe_load(topics[T.AXLES_NEXT].offered_qos_profiles)
    assert ahead['history'] == 'keep_all'
    (shape,) = yaml.safe_load(topics[T.shape_topic('deck')].offered_qos_profiles)
    assert shape['depth'] == 1000
