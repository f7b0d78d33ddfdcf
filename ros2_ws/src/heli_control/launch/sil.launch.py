"""The node graph of one SIL run, as ``scripts/run_sil.sh --mode lockstep|realtime`` starts it.

    ros2 launch heli_control sil.launch.py
    ros2 launch heli_control sil.launch.py mode:=realtime controller:=bsmc seed:=3
    ros2 launch heli_control sil.launch.py --show-args

Starts the run monitor, observer, trajectory, controller and plant (the graph of
heli_control.tools.launch_sil), the recorder unless ``record:=false``, the visualization
node in realtime (in lockstep with ``visualization:=true``) and the estimator when the run
flies on the estimate (``state_source:=estimate``, or ``controller.state_source: estimate`` in
a parameter file) unless ``estimator:=false``. Every node gets the packages'
parameter files (timing.yaml, helicopter.yaml, faults.yaml, sensors.yaml, controller.yaml;
realtime.yaml after them in realtime), then ``params_file``, then the run's overrides
(:func:`run_parameters`). With a namespace, every node runs in it and /clock (absolute by ROS
design) is remapped into it, so vehicles in different namespaces keep their lockstep clocks
apart (vehicle.launch.py).

The monitor writes OUT/metrics.json and OUT/timeseries.npz when the plant reports the end, then
exits; the launch then shuts down, giving the recorder 15 s to finish the bag OUT/bag
(``heli_analyze OUT/bag`` analyses it). A lockstep run gives the same metrics.json and
timeseries.npz as ``scripts/run_sil.sh`` with the same options. Plant, observer and controller
run under SCHED_FIFO at ``realtime_priority`` where this process may use it, monitor and
trajectory niced, as heli_control.graph.processes schedules them.
"""

import os
from pathlib import Path
import shlex

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    OpaqueFunction,
    RegisterEventHandler,
    SetEnvironmentVariable,
    Shutdown,
    TimerAction,
    UnsetEnvironmentVariable,
)
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from heli_control.graph import processes

#: The packages' parameter files, in the order the nodes merge them.
PARAMETER_FILES = (('heli_msgs_py', 'timing.yaml'), ('heli_sim', 'helicopter.yaml'),
                   ('heli_sim', 'faults.yaml'), ('heli_sim', 'sensors.yaml'),
                   ('heli_control', 'controller.yaml'))
REALTIME_FILE = ('heli_msgs_py', 'realtime.yaml')
#: The recorder finishes the bag on SIGINT: what is still queued, then the MCAP summary.
RECORDER_FINISH_S = 15.0
#: After a failed plant: the monitor's time to write metrics.json from the plant's last status.
MONITOR_FINISH_S = 5.0


def run_parameters(mode, controller, variant, scenario, seed, duration_s, control_rate_hz,
                   record, visualization, use_sim_time=False, state_source=None,
                   estimator=True):
    """The run's overrides of the parameter files, for every node (launch_sil's
    run_params.yaml). ``control_rate_hz`` None: the files' rate (1000 Hz, realtime 200 Hz);
    ``state_source`` None: the files' (truth); ``estimator`` False: on the estimate, another
    stack's estimator (not waited for)."""
    estimate = state_source == 'estimate'
    params = {
        'controller_type': controller,
        'controller.variant': variant,
        'reference.scenario': scenario,
        'disturbance.seed': seed,
        'timing.mode': mode,
        # Odometry subscribers the plant waits for before the first step: observer, trajectory,
        # controller, monitor (on the estimate: trajectory, monitor and the estimator if it
        # runs; the observer and the controller subscribe odometry/filtered), and the recorder
        # and the visualization node when they run.
        'timing.expected_subscribers': ((2 + int(estimator) if estimate else 4)
                                        + int(record) + int(visualization)),
        'timing.wait_for_monitor': True,
        'timing.duration_s': duration_s,
        # The nodes compute on their inputs' stamps; their clocks follow /clock only if asked.
        'use_sim_time': mode == 'lockstep' and use_sim_time,
    }
    if control_rate_hz is not None:
        params['timing.control_rate_hz'] = control_rate_hz
    if state_source is not None:
        params['controller.state_source'] = state_source
    return params


def _flag(name, text):
    """A launch argument's true/false (as launch's IfCondition reads it)."""
    if text.lower() in ('true', '1'):
        return True
    if text.lower() in ('false', '0'):
        return False
    raise ValueError(f"launch argument '{name}': expected true or false, got {text!r}")


def _config(package, name):
    return os.path.join(get_package_share_directory(package), 'config', name)


def _scheduling_prefix(exe, mode, rt_priority):
    """``chrt``/``nice`` before the node's command: processes.scheduling's classes."""
    prio = processes.fifo_priority(exe, mode, rt_priority)
    if prio:
        return f'chrt -f {prio}'
    if processes.niced(exe, mode):
        return f'nice -n {processes.BACKGROUND_NICENESS}'
    return None


def _dds_environment():
    """Actions giving the nodes processes.keep_dds_local's environment (loopback DDS)."""
    env = dict(os.environ)
    processes.keep_dds_local(env)
    actions = [SetEnvironmentVariable(k, v) for k, v in env.items() if os.environ.get(k) != v]
    actions += [UnsetEnvironmentVariable(k) for k in os.environ if k not in env]
    return actions


def _graph(context):
    """The nodes of the run, from the launch arguments' values."""
    def arg(name):
        return LaunchConfiguration(name).perform(context)

    mode, controller, seed = arg('mode'), arg('controller'), int(arg('seed'))
    rate = arg('control_rate_hz')
    record = _flag('record', arg('record'))
    sim_time = _flag('use_sim_time', arg('use_sim_time'))
    shown = arg('visualization')
    visualization = mode == 'realtime' if shown == 'auto' else _flag('visualization', shown)
    namespace = arg('namespace').strip('/')
    out = _output_directory(arg('out'), mode, controller, seed, namespace)
    files = _parameter_files(mode, arg('params_file'))
    # auto: the files' controller.state_source, which also says whether the estimator runs
    given = None if arg('state_source') == 'auto' else arg('state_source')
    source = processes.state_source(files, given)
    estimator = _flag('estimator', arg('estimator'))
    if not estimator and source != 'estimate':
        raise ValueError("launch argument 'estimator': false only when flying on the estimate "
                         '(state_source:=estimate, or controller.state_source in params_file)')
    overrides = run_parameters(mode, controller, arg('variant'), arg('scenario'), seed,
                               float(arg('duration')), None if rate == 'auto' else float(rate),
                               record, visualization, sim_time, source, estimator)
    rt_priority = processes.realtime_priority_allowed(int(arg('realtime_priority')))

    def vehicle(exe):
        """What every node of the vehicle shares: namespace, /clock, output, scheduling."""
        return {'exec_name': exe, 'namespace': '/' + namespace if namespace else None,
                # /clock is absolute by ROS design: give each vehicle its own.
                'remappings': [('/clock', f'/{namespace}/clock')] if namespace else None,
                'output': 'screen', 'emulate_tty': True,
                'prefix': _scheduling_prefix(exe, mode, rt_priority)}

    graph = _nodes(vehicle, files, overrides, out, record, visualization,
                   estimator=source == 'estimate' and estimator)
    return [*_dds_environment(), *graph]


def _output_directory(given, mode, controller, seed, namespace):
    """OUT: ``given``, else runs/<mode>-<controller>-seed<N>[-<namespace>]; made, and without
    a previous run's metrics.json."""
    out = given or (f'runs/{mode}-{controller}-seed{seed}'
                    + (f"-{namespace.replace('/', '_')}" if namespace else ''))
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    (out / 'metrics.json').unlink(missing_ok=True)   # the monitor writes it at the end
    return out


def _parameter_files(mode, params_file):
    """The files every node merges, in order: the packages', realtime.yaml in realtime, then
    ``params_file``'s (space-separated)."""
    files = [_config(package, name) for package, name in PARAMETER_FILES]
    if mode == 'realtime':
        files.append(_config(*REALTIME_FILE))
    files += [str(Path(f).resolve()) for f in shlex.split(params_file)]
    return files


def _nodes(vehicle, files, overrides, out, record, visualization, estimator=False):
    """The run's nodes (the recorder, the visualization node and the estimator if asked), then
    the handlers of their exits that end the run."""
    monitor = Node(package='heli_control', executable='monitor', **vehicle('monitor'),
                   parameters=[*files, overrides, {'output_dir': str(out)}])
    nodes = [
        monitor,
        Node(package='heli_control', executable='observer', **vehicle('observer'),
             parameters=[*files, overrides]),
        Node(package='heli_control', executable='trajectory', **vehicle('trajectory'),
             parameters=[*files, overrides]),
        Node(package='heli_control', executable='controller', **vehicle('controller'),
             parameters=[*files, overrides]),
    ]
    if estimator:
        nodes.append(Node(package='heli_control', executable='estimator',
                          **vehicle('estimator'), parameters=[*files, overrides]))
    handlers = []
    if record:
        recorder = Node(package='heli_control', executable='recorder', **vehicle('recorder'),
                        parameters=[*files, overrides,
                                    {'bag_path': str(out / 'bag'), 'overwrite': True}],
                        sigterm_timeout=str(RECORDER_FINISH_S))
        nodes.append(recorder)
        handlers.append(_on_recorder_start_failure(recorder))
    if visualization:
        nodes.append(Node(package='heli_control', executable='visualization',
                          **vehicle('visualization'), parameters=[*files, overrides]))
    plant = Node(package='heli_sim', executable='plant', **vehicle('plant'),
                 parameters=[*files, overrides])
    nodes.append(plant)
    handlers += _run_end(plant, monitor, out)
    return [*nodes, *handlers]


def _on_recorder_start_failure(recorder):
    """Shut the launch down when the recorder could not start recording."""
    # Exit code 2: it could not start recording (e.g. an unwritable bag path), and the
    # plant would wait for it. Any other exit: the run goes on unrecorded.
    return RegisterEventHandler(OnProcessExit(
        target_action=recorder,
        on_exit=lambda event, _: [Shutdown(
            reason='the recorder failed at start (record:=false runs without it)')]
        if event.returncode == 2 else None))


def _run_end(plant, monitor, out):
    """What ends the run: a failed plant (after the monitor's time to write), the monitor's
    exit."""
    # A plant that failed (e.g. its subscribers did not come up in time) ends the run, after
    # the monitor has had the time to write what it has: nothing else would end it.
    plant_failed = RegisterEventHandler(OnProcessExit(
        target_action=plant,
        on_exit=lambda event, _: [TimerAction(period=MONITOR_FINISH_S, actions=[Shutdown(
            reason=f'the plant exited with code {event.returncode}')])]
        if event.returncode else None))
    # The monitor exits once it has written metrics.json (or the run failed): the run is over.
    monitor_done = RegisterEventHandler(OnProcessExit(
        target_action=monitor,
        on_exit=[Shutdown(reason=f'the run monitor finished (results in {out})')]))
    return [plant_failed, monitor_done]


def generate_launch_description():
    """The launch arguments (``--show-args``) and the run's node graph."""
    return LaunchDescription([*_run_arguments(), *_graph_arguments(),
                              OpaqueFunction(function=_graph)])


def _run_arguments():
    """The run's options, as the launcher's: mode, controller, flight and rate."""
    return [
        DeclareLaunchArgument(
            'mode', default_value='lockstep', choices=['lockstep', 'realtime'],
            description='lockstep: the nodes step together, deterministic, on simulated time '
                        '(/clock from the plant); realtime: the same nodes on wall-clock timers'),
        DeclareLaunchArgument(
            'controller', default_value='dobc', choices=['dobc', 'bsmc'],
            description="dobc: the paper's disturbance-observer-based controller; bsmc: the "
                        'sliding-mode baseline (controller_type)'),
        DeclareLaunchArgument(
            'variant', default_value='corrected', choices=['paper', 'corrected'],
            description="paper: the equations exactly as written; corrected: with controller."
                        "yaml's corrections.* (controller.variant)"),
        DeclareLaunchArgument(
            'scenario', default_value='slalom',
            choices=['slalom', 'hover', 'step', 'circle', 'figure8', 'waypoints', 'external'],
            description='reference trajectory: slalom is eq. (95) of Section 5; external holds '
                        'the start until a setpoint arrives (reference.scenario)'),
        DeclareLaunchArgument(
            'seed', default_value='0',
            description='seed of the model uncertainty Delta of the disturbance, an integer '
                        '>= 0 (disturbance.seed)'),
        DeclareLaunchArgument(
            'duration', default_value='25.0',
            description='simulated seconds, > 0 (timing.duration_s)'),
        DeclareLaunchArgument(
            'state_source', default_value='auto', choices=['auto', 'truth', 'estimate'],
            description="what the observer and the controller fly on: truth, the plant's "
                        "odometry; estimate, the estimator node's EKF on the sensors "
                        "(odometry/filtered); auto: the parameter files' "
                        '(controller.state_source)'),
        DeclareLaunchArgument(
            'control_rate_hz', default_value='auto',
            description='observer and controller rate in Hz; auto: the parameter files\' '
                        '(1000 Hz; realtime 200 Hz, realtime.yaml) (timing.control_rate_hz)'),
    ]


def _graph_arguments():
    """Where and how the graph runs: namespace, the optional nodes, clocks, output, extra
    parameter files, scheduling."""
    return [
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='ROS namespace of the vehicle, e.g. heli1 (/clock is remapped into it); '
                        'empty: none'),
        DeclareLaunchArgument(
            'record', default_value='true', choices=['true', 'false'],
            description='record every topic to the MCAP bag OUT/bag (the recorder node)'),
        DeclareLaunchArgument(
            'estimator', default_value='true', choices=['true', 'false'],
            description="flying on the estimate, start the stack's estimator node; false: "
                        "another stack's estimator publishes odometry/filtered (one per "
                        'control period; in lockstep one per sample, stamped with it)'),
        DeclareLaunchArgument(
            'visualization', default_value='auto', choices=['auto', 'true', 'false'],
            description='start the visualization node (markers on visualization/markers); '
                        'auto: in realtime only (in lockstep its subscriptions add two '
                        'receptions to every step)'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false', choices=['true', 'false'],
            description="lockstep: every node's ROS clock follows the plant's /clock, so their "
                        'diagnostics are stamped in simulated time; false: the nodes compute on '
                        "their inputs' stamps and receive no /clock (one message per step and "
                        'node less)'),
        DeclareLaunchArgument(
            'out', default_value='',
            description='output directory for metrics.json, timeseries.npz and the bag; '
                        'empty: runs/<mode>-<controller>-seed<N>[-<namespace>] under the '
                        'working directory'),
        DeclareLaunchArgument(
            'params_file', default_value='',
            description='extra ROS parameter file(s) for every node, applied over the '
                        "packages' (space-separated, later ones win); empty: none"),
        DeclareLaunchArgument(
            'realtime_priority', default_value=str(processes.DEFAULT_RT_PRIORITY),
            description='SCHED_FIFO priority of plant, observer and controller (1-99; the '
                        'plant one above in realtime); 0, or without CAP_SYS_NICE or an '
                        'rtprio limit: normal scheduling'),
    ]
