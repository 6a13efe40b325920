"""rosbag2-layout MCAP bags: the names of :mod:`msg_tools.bag_write` (writer, interface
definitions, type hashes, QoS, recorder schema), :mod:`msg_tools.bag_read` (reader, summary,
replay schema) and :mod:`msg_tools.bag_recover` (crash recovery) in one place, for importers
that say ``from msg_tools.bag import ...``.
"""
from __future__ import annotations

from .bag_read import REPLAY_SCHEMA, BagMessage, bag_files, bag_info, read_bag
from .bag_recover import RecoveryReport, recover_bag
from .bag_write import BEST_EFFORT_TOPICS, DAMAGE_TOPIC, DEFAULT_CHUNK_SIZE, \
    DEFAULT_FLUSH_PERIOD, METADATA_VERSION, PIPELINE_TOPICS, RECORDER_SCHEMA, BagWriter, \
    TopicInfo, find_interface_file, known_topic_type, message_definition, normalize_type_name, \
    parse_topic_entry, qos_profile, type_hash

__all__ = [
    'BagWriter', 'BagMessage', 'RecoveryReport', 'TopicInfo', 'recover_bag', 'read_bag',
    'bag_info', 'bag_files', 'message_definition', 'type_hash', 'normalize_type_name',
    'qos_profile', 'find_interface_file', 'METADATA_VERSION', 'DEFAULT_FLUSH_PERIOD',
    'DEFAULT_CHUNK_SIZE', 'PIPELINE_TOPICS', 'BEST_EFFORT_TOPICS', 'DAMAGE_TOPIC',
    'RECORDER_SCHEMA', 'REPLAY_SCHEMA', 'known_topic_type', 'parse_topic_entry',
]
