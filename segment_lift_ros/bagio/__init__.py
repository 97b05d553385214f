"""rosbag2 bag directories with MCAP storage: write, read, recover, analyse (docs/design.md §7).

A bag is a directory holding ``metadata.yaml`` (rosbag2 metadata version 9) and one or more
``.mcap`` files (profile ``ros2``, schema encoding ``ros2msg`` with the full message definition,
message encoding ``cdr``, zstd/lz4-compressed chunks). ``ros2 bag info/play``, ``rosbags`` and
the ``mcap`` library all read it. No module here imports rclpy: the recorder node and the replay
tool are the ROS adapters.

* :mod:`.msgdefs`   — message definitions and type hashes (rosbags' ROS 2 Jazzy typestore)
* :mod:`.metadata`  — ``metadata.yaml`` and the QoS-profile YAML strings
* :mod:`.writer`    — :class:`BagWriter`: chunked, periodically flushed, split by size/duration
* :mod:`.reader`    — raw message iteration over a bag (seeking, or tolerant of a dead writer)
* :mod:`.recover`   — rewrite truncated MCAP files and regenerate ``metadata.yaml``
* :mod:`.recording` — what a live recording takes, its run data, the writer thread
* :mod:`.messages`  — deserialized messages of chosen topics, the run's namespace (rosbags)
* :mod:`.series`    — one JointState / reference topic as arrays in stamp order
* :mod:`.runs`      — :func:`load_run`: a recorded lift run joined on one timeline
"""
from .messages import (BagDataError, SkipCounts, TopicMessages, normalize_namespace,
                       read_topic_messages, resolve_bag_path)
from .metadata import (METADATA_FILE, BagMetadata, QosProfileDict, dump_qos_profiles,
                       load_metadata, parse_qos_profiles, read_run_config)
from .reader import BagInfo, RawMessage, read_bag_info, read_messages
from .recover import RecoverReport, recover_bag
from .runs import JOIN_MODES, SIGNAL_TOPICS, RunData, load_run
from .series import JointSeries, ReferenceSeries, joint_series, reference_series
from .writer import BagWriter, TopicInfo

__all__ = ['JOIN_MODES', 'METADATA_FILE', 'SIGNAL_TOPICS', 'BagDataError', 'BagInfo',
           'BagMetadata', 'BagWriter', 'JointSeries', 'QosProfileDict', 'RawMessage',
           'RecoverReport', 'ReferenceSeries', 'RunData', 'SkipCounts', 'TopicInfo',
           'TopicMessages', 'dump_qos_profiles', 'joint_series', 'load_metadata', 'load_run',
           'normalize_namespace', 'parse_qos_profiles', 'read_bag_info', 'read_messages',
           'read_run_config', 'read_topic_messages', 'recover_bag', 'reference_series',
           'resolve_bag_path']
