"""The recorder node's parameters, without ROS: the table and what the values build.

Every parameter but ``flush_period`` is fixed at start: the bag, its options and the topic
scope exist from the first message on. :func:`topics_of` and :func:`open_bag` turn
the declared values (name -> value, as ``nodes._runtime.declare_table`` returns them) into
the :class:`~.recording.RecordingTopics` (scope, progress source) and the
:class:`~.writer.BagWriter` of the run.
"""
from __future__ import annotations

from typing import Any, Mapping

from segment_lift_ros import names
from segment_lift_ros.parameters import Param

from .recording import RecordingScope, RecordingTopics, open_run_bag
from .writer import BagWriter


def _fixed(*args, **kwargs) -> Param:
    """A parameter read once at start (``ros2 param set`` refuses it)."""
    return Param(*args, **kwargs, read_only=True)


PARAMETERS = (
    _fixed('output_dir', '', "bag directory to create (must not exist); '' = "
           'bags/<scenario>_<YYYYmmdd-HHMMSS> under the working directory'),
    _fixed('scenario', '', 'scenario name, stored in custom_data'),
    _fixed('scenario_file', '', 'scenario YAML path; its content is embedded in the bag'),
    _fixed('params_files', [''], 'params YAML paths; their contents are embedded in the bag '
           '(empty strings ignored)'),
    _fixed('custom_data', [''], "extra custom_data entries 'key=value' (e.g. method=proposed)"),
    _fixed('namespace', '', "namespace to record; '' = this node's namespace "
           f"({names.DEFAULT_NAMESPACE} when that is '/'), '/' = every topic"),
    _fixed('extra_topics', list(names.GLOBAL_RECORDED_TOPICS), 'absolute topics recorded too'),
    _fixed('include_regex', '', "record only topics this regex finds in the name ('' = all)"),
    _fixed('exclude_regex', '', "never record topics this regex finds ('' = none)"),
    _fixed('include_hidden', False, 'also record hidden topics (a name part starting _)'),
    _fixed('split_size_bytes', 0, 'start a new .mcap before it exceeds this size (0 = never)',
           'B', 0, 2**62),
    _fixed('split_duration_s', 0.0, 'start a new .mcap after this much log time (0 = never)',
           's', 0.0, 1e9),
    _fixed('compression', 'zstd', 'MCAP chunk compression: zstd, lz4 or none'),
    _fixed('chunk_size_bytes', 1 << 20, 'uncompressed chunk size', 'B', 1024, 1 << 30),
    Param('flush_period', 1.0, 'a pending chunk is written at least this often (set live: '
          'from the next check on)', 's', 0.01, 3600.0),
    _fixed('discovery_period', 0.5, 'topic discovery period (steady clock)', 's', 0.05, 60.0),
    _fixed('queue_depth', 1000, 'keep-last depth of each recording subscription, messages',
           '-', 1, 1000000),
    _fixed('fsync', False, 'fsync every chunk (survives power loss; slower)'),
    _fixed('progress_topic', names.RECORDER_PROGRESS, 'std_msgs/Header with the stamp of the '
           'latest progress_source message received; a lockstep plant paces itself on it so '
           "a busy recorder never loses messages ('' = off)"),
    _fixed('progress_source', names.PLANT_DISPLACEMENT, 'topic (relative to the recording '
           'namespace) whose stamps progress_topic reports'),
    _fixed('ready_topics', list(names.LOOP_STEP_TOPICS), 'topics (relative to the recording '
           'namespace) subscribed and matched before progress_topic announces the recording '
           "ready, so a lockstep plant pacing on it starts with all of them in the bag ('' "
           'entries ignored)'),
)


def scope_of(values: Mapping[str, Any], node_namespace: str) -> RecordingScope:
    """The topics the parameters ask for, for a node in ``node_namespace``."""
    return RecordingScope.from_options(
        values['namespace'], node_namespace, values['extra_topics'], values['include_regex'],
        values['exclude_regex'], values['include_hidden'])


def topics_of(values: Mapping[str, Any], node_namespace: str) -> RecordingTopics:
    """The topic table of a recorder in ``node_namespace``: its scope and progress source
    (``progress_source`` and ``ready_topics`` below the recorded namespace, or the node's when
    every topic is recorded; no progress source when ``progress_topic`` is '')."""
    scope = scope_of(values, node_namespace)
    base = scope.namespace if scope.namespace != '/' else node_namespace   # '/': every topic
    source = names.topic_name(base, values['progress_source'])
    ready = [names.topic_name(base, t) for t in values['ready_topics'] if t]
    return RecordingTopics(scope, source if values['progress_topic'] else '', ready)


def open_bag(values: Mapping[str, Any]) -> BagWriter:
    """The run's new bag with the parameters' location, run data and writer options."""
    return open_run_bag(values['output_dir'], values['scenario'], values['scenario_file'],
                        values['params_files'], values['custom_data'],
                        compression=values['compression'],
                        chunk_size=values['chunk_size_bytes'],
                        flush_period=values['flush_period'],
                        split_size_bytes=values['split_size_bytes'],
                        split_duration_s=values['split_duration_s'], fsync=values['fsync'])
