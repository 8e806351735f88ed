"""
The parameters each node declares: name, default, description and allowed values (a table).

Read by :class:`vbi_twin.nodes.runtime.TwinNode` (declared with their ranges, read-only, on top
of the common ones), by the launcher's parameter files and by ``vbi-twin config``.
"""

from vbi_twin.core.traffic import DEFAULT_VEHICLE_MODEL, VEHICLE_MODELS
from vbi_twin.io.traffic import VEHICLE_MODEL_HELP
from vbi_twin.nodes.params import choice, flag, integer, names, number, Setting, text


#: ``bridge_node``.
BRIDGE = (
    Setting('mode', 'lockstep', "'lockstep' (as fast as possible, deterministic) or "
            "'realtime' (paced to the wall clock x rate)", choice('lockstep', 'realtime')),
    Setting('rate', 1.0, 'realtime mode: simulated seconds per wall second',
            number(0.0, 1000.0, lo_open=True)),
    Setting('truck_timeout', 2.0, 'wall s without progress after which a truck is dropped',
            number(0.0, lo_open=True)),
    Setting('truck_wait_limit', 60.0, 'wall s without progress after which a truck is '
            'dropped although it still reports itself alive on /vbi/trucks/status (held '
            'back by a lagging reader, or waiting for a message being repaired)',
            number(0.0, lo_open=True)),
    Setting('start_timeout', 60.0, 'wall s to wait for every truck to register',
            number(0.0, lo_open=True)),
    Setting('wait_for_subscribers', 0, 'number of /vbi/steps subscribers (the monitor) to '
            'wait for before step 0 (at most start_timeout)', integer(0, 1000)),
    Setting('wait_for_midspan', 0, 'number of /vbi/midspan subscribers to wait for before '
            'step 0 besides the recorders', integer(0, 1000)),
    Setting('wait_for_recorders', 0, 'number of recorders (reading /clock, the shapes, the '
            'slope and /vbi/surface/block) to wait for before step 0, on top of '
            'wait_for_subscribers', integer(0, 1000)),
    Setting('wait_for_step_recorders', 0, 'how many of those recorders read the per-step '
            '/vbi/midspan and /vbi/surface too', integer(0, 1000)),
    Setting('shape_period', 0.02, 'sim s between deflected-shape and slope messages '
            '(0: every step)', number(0.0)),
    Setting('clock_period', 0.0, 'sim s between /clock messages (0: at every exchange, '
            'i.e. every block of K steps)', number(0.0)),
    Setting('steps_period', 0.01, 'sim s of steps per /vbi/steps message, the monitor\'s '
            'input (0: one step per message)', number(0.0, 10.0)),
    Setting('diagnostics_period', 1.0, 'wall s between /vbi/bridge/status and '
            '/diagnostics messages', number(0.0, lo_open=True)),
    Setting('ack_timeout', 30.0, 'wall s to wait at the end for the readers (monitor, '
            'recorders) to acknowledge the last samples', number(0.0)),
    Setting('exit_when_done', True, 'exit after the last step', flag),
    Setting('runs', 1, 'runs the bridge serves: at the end of each run before the last it '
            'holds for vbi/reset (0: holds after every run, until stopped)',
            integer(0, 10 ** 6)),
)

#: ``truck_node``.
TRUCK = (
    Setting('vehicle_subset', ['*'], "names of the vehicles this node simulates ('*': all "
            'vehicles of vehicles.names)', names),
    Setting('state_period', 0.01, 'sim s between /vbi/trucks/<name>/state messages '
            '(0: every step, negative: none)', number()),
    Setting('wait_for_subscribers', 1, 'readers to wait for before registering: the '
            'bridge (on /vbi/axles/block) and, past 1, viewers of /vbi/axles',
            integer(0, 1000)),
    Setting('wait_for_monitor', 0, 'number of monitors to wait for on the traffic topics '
            '(/vbi/traffic/vehicles and /vbi/traffic/loads) before registering',
            integer(0, 1000)),
    Setting('wait_for_recorders', 0, 'number of recorders (reading /vbi/axles/block and '
            'the vehicle state topics) to wait for too', integer(0, 1000)),
    Setting('wait_for_step_recorders', 0, 'how many of those recorders read the per-step '
            '/vbi/axles and /vbi/axles/next too', integer(0, 1000)),
    Setting('exit_when_done', True, "exit when the bridge reports 'finished'", flag),
    Setting('traffic_file', '', 'feed of vehicle records (CSV or TMG W records) to run '
            'on the slots (empty: the configured vehicles)', text),
    Setting('traffic_format', 'auto', 'format of traffic_file',
            choice('auto', 'csv', 'tmg', 'tmg-pipe')),
    Setting('traffic_topic', '', 'live source: std_msgs/String topic of records, one CSV '
            'line per vehicle (empty: none)', text),
    Setting('traffic_vehicle_model', DEFAULT_VEHICLE_MODEL, VEHICLE_MODEL_HELP,
            choice(*VEHICLE_MODELS)),
    Setting('traffic_start_gap', 5.0, 'rigid road (m) before the corridor at which a '
            'feed vehicle enters', number(0.0, 1e4)),
    Setting('pace_rate', 0.0, 'run ahead of the bridge at most rate x the wall time since '
            'registration (0: unpaced; for realtime runs)', number(0.0)),
)

#: ``monitor_node``.
MONITOR = (
    Setting('impact_limit', 1.33, 'crossing 1+IM above which /diagnostics warns',
            number(0.0, lo_open=True)),
    Setting('publish_period', 0.01, 'sim s between running 1+IM messages', number(0.0)),
    Setting('diagnostics_period', 1.0, 'wall s between /diagnostics messages',
            number(0.0, lo_open=True)),
    Setting('history_dir', '', 'directory for midspans.csv and histories.npz of the run '
            '(empty: none)', text),
    Setting('finish_grace', 30.0, "wall s without progress, once the bridge has reported "
            "'finished', after which the missing steps are given up", number(0.0)),
    Setting('exit_when_done', True, 'exit once the run is finished', flag),
    Setting('crossings_csv', '', 'CSV file to append a row to at the end of every crossing '
            '(empty: none)', text),
    Setting('traffic', False, 'the vehicles are the slots of a traffic stream (loads and '
            'names from /vbi/traffic/vehicles)', flag),
)

#: ``estimator_node``.
ESTIMATOR = (
    Setting('params', [''], 'configuration keys to estimate (e.g. soil1.winkler '
            'deck.modulus)', names),
    Setting('measurements_file', '', 'CSV file t_s,<sensor names> on the vehicles\' clock '
            '(empty: measurements_topic)', text),
    Setting('measurements_topic', '', 'topic of the measurements (sensor_msgs/JointState; '
            'empty: measurements_file)', text),
    Setting('traffic_file', '', 'the traffic feed of the run (its vehicles by name; '
            'empty: the configured vehicles)', text),
    Setting('traffic_format', 'auto', 'format of traffic_file', text),
    Setting('traffic_vehicle_model', DEFAULT_VEHICLE_MODEL, 'the truck node\'s '
            'traffic_vehicle_model (its vehicles as sprung masses or rigid bodies)',
            choice(*VEHICLE_MODELS)),
    Setting('traffic_start_gap', 5.0, 'the truck node\'s traffic_start_gap (m)',
            number(0.0, 1000.0)),
    Setting('band', 0.3, 'half-width of each parameter\'s band, a fraction of its '
            'reference (0.3: +-30 %)', number(0.0, 10.0, lo_open=True)),
    Setting('reference_updates', 1, 'first updates whose mean is the band\'s centre',
            integer(1, 1000)),
    Setting('noise_std', 0.0, 'measurement noise std for every sensor (SI; 0: the '
            'sensors\' noise or estimated from the residuals)', number(0.0)),
    Setting('max_iterations', 20, 'Levenberg-Marquardt iterations per update',
            integer(1, 1000)),
    Setting('workers', 1, 'processes of one update (the perturbed models)',
            integer(1, 64)),
    Setting('replay', True, 'with measurements_file: publish its rows on the '
            'measurement topic as /clock reaches their time (recorded and drawn next to '
            'the twin\'s sensors)', flag),
    Setting('worker_nice', 10, 'added to the CPU niceness of the worker process (0-19: '
            'the bridge and the trucks get the CPU first)', integer(0, 19)),
    Setting('block_steps', 0, 'steps per exchange of the live run (0: from '
            'solver.coupling and solver.block_steps)', integer(0, 100000)),
    Setting('end_timeout', 120.0, 'wall s after the end of the run after which the node '
            'exits with updates still queued', number(0.0)),
)
