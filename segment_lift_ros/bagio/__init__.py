"""rosbag2 bag directories with MCAP storage: write, read, recover (DESIGN §7).

A bag is a directory holding ``metadata.yaml`` (rosbag2 metadata version 9) and one or more
``.mcap`` files (profile ``ros2``, schema encoding ``ros2msg`` with the full message definition,
message encoding ``cdr``, zstd/lz4-compressed chunks). ``ros2 bag info/play``, ``rosbags`` and
the ``mcap`` library all read it. No module here imports rclpy: the recorder node and the replay
tool are the ROS adapters.

* :mod:`.msgdefs`  — message definitions and type hashes (rosbags' ROS 2 Jazzy typestore)
* :mod:`.metadata` — ``metadata.yaml`` and the QoS-profile YAML strings
* :mod:`.writer`   — :class:`BagWriter`: chunked, periodically flushed, split by size/duration
* :mod:`.reader`   — raw message iteration over a bag (seeking, or tolerant of a dead writer)
* :mod:`.recover`  — rewrite truncated MCAP files and regenerate ``metadata.yaml``
"""
from .metadata import (METADATA_FILE, BagMetadata, QosProfileDict, dump_qos_profiles,
                       load_metadata, parse_qos_profiles, read_run_config)
from .reader import BagInfo, RawMessage, read_bag_info, read_messages
from .recover import RecoverReport, recover_bag
from .writer import BagWriter, TopicInfo

__all__ = ['METADATA_FILE', 'BagInfo', 'BagMetadata', 'BagWriter', 'QosProfileDict',
           'RawMessage', 'RecoverReport', 'TopicInfo', 'dump_qos_profiles', 'load_metadata',
           'parse_qos_profiles', 'read_bag_info', 'read_messages', 'read_run_config',
           'recover_bag']
