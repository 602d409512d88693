"""
A bag's `metadata.yaml` (rosbag2 version 9, as Jazzy's rosbag2 writes it), from its MCAP file.

Everything `metadata.yaml` says is in the MCAP file too (channels with their type, QoS and
type hash; message counts; the log-time range), so :func:`bag_metadata` builds it from a
:class:`~biped_control.bag.mcap_file.FileIndex`, whether the index was kept while recording
or rebuilt by a scan of a killed recorder's file. Pure: no rclpy.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from biped_control.bag.mcap_file import FileIndex
from biped_control.yaml_file import YamlFileError, read_yaml

#: rosbag2 metadata version and the ROS distribution written (Jazzy's rosbag2 0.26).
BAG_VERSION = 9
ROS_DISTRO = 'jazzy'
METADATA_FILE = 'metadata.yaml'
#: MCAP channel metadata keys of rosbag2's MCAP storage plugin.
QOS_KEY = 'offered_qos_profiles'
TYPE_HASH_KEY = 'topic_type_hash'


class MetadataError(ValueError):
    """`metadata.yaml` is missing or unreadable; the message says what to do."""


def _topics(index: FileIndex) -> list[dict[str, Any]]:
    topics = []
    for channel_id, channel in sorted(index.channels.items()):
        schema = index.schemas.get(channel.schema_id)
        topics.append({
            'topic_metadata': {
                'name': channel.topic,
                'type': schema.name if schema is not None else '',
                'serialization_format': channel.message_encoding,
                'offered_qos_profiles': yaml.safe_load(channel.metadata.get(QOS_KEY) or '[]')
                or [],
                'type_description_hash': channel.metadata.get(TYPE_HASH_KEY, ''),
            },
            'message_count': index.counts.get(channel_id, 0),
        })
    return topics


def bag_metadata(index: FileIndex, file_name: str) -> dict[str, Any]:
    """Build the `rosbag2_bagfile_information` of a bag whose file `file_name` has `index`."""
    start = index.start or 0
    duration = (index.end - start) if index.end is not None else 0
    count = index.message_count
    return {
        'version': BAG_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': _topics(index),
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': count}],
        'custom_data': None,
        'ros_distro': ROS_DISTRO,
    }


def dump(information: dict[str, Any]) -> str:
    """Return the YAML text of a `rosbag2_bagfile_information` (also the MCAP's record)."""
    return yaml.safe_dump(information, sort_keys=False)


def write_metadata(directory: Path, information: dict[str, Any]) -> None:
    """Write `directory/metadata.yaml` atomically (a temporary file renamed over it)."""
    text = yaml.safe_dump({'rosbag2_bagfile_information': information}, sort_keys=False)
    path = Path(directory) / METADATA_FILE
    tmp = path.with_suffix('.yaml.tmp')
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def read_metadata(directory: Path) -> dict[str, Any]:
    """
    Return the `rosbag2_bagfile_information` of a bag directory, or MetadataError.

    The error is one line naming the file and what is wrong with it (missing, not text, not
    YAML, a field missing or of the wrong type) and what to do: `biped_bag reindex`, which
    rebuilds `metadata.yaml` from the MCAP file.
    """
    path = Path(directory) / METADATA_FILE
    if not Path(directory).is_dir():
        raise MetadataError(f'{directory}: not a bag directory')
    if not path.is_file():
        raise MetadataError(f'{directory}: no {METADATA_FILE} (a recorder that was killed '
                            f'leaves none); run `biped_bag reindex {directory}`')
    remedy = f'run `biped_bag reindex {directory}`'
    try:
        document = read_yaml(path, f'bag {METADATA_FILE}')
    except YamlFileError as err:
        raise MetadataError(f'{err}; {remedy}') from None
    try:
        information = _field(document, ('rosbag2_bagfile_information',), dict)
        _check_information(information)
    except ValueError as err:
        raise MetadataError(f'{path}: {err}; {remedy}') from None
    return information


def _field(mapping: Any, keys: tuple[str, ...], kind: type) -> Any:
    """Return ``mapping[keys[0]][keys[1]]...``, checked to be a `kind`; ValueError if not."""
    value = mapping
    for depth, key in enumerate(keys):
        if not isinstance(value, dict) or key not in value:
            where = '.'.join(keys[:depth]) or 'the file'
            raise ValueError(f"no '{key}' in {where}")
        value = value[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise ValueError(f"{'.'.join(keys)}: expected {_KIND_WORDS[kind]}, got "
                         f'{type(value).__name__}')
    return value


_KIND_WORDS = {dict: 'a mapping', list: 'a list', int: 'an integer', str: 'a string'}


def _check_information(information: dict[str, Any]) -> None:
    """Check the fields that `biped_bag info` and `play` read; ValueError naming the first."""
    _field(information, ('starting_time', 'nanoseconds_since_epoch'), int)
    _field(information, ('duration', 'nanoseconds'), int)
    _field(information, ('message_count',), int)
    for key in ('relative_file_paths', 'topics_with_message_count'):
        if information.get(key) is not None:
            _field(information, (key,), list)
    if not all(isinstance(name, str) for name in information.get('relative_file_paths') or []):
        raise ValueError('relative_file_paths: expected a list of file names')
    for i, entry in enumerate(information.get('topics_with_message_count') or []):
        where = f'topics_with_message_count[{i}]'
        try:
            _field(entry, ('message_count',), int)
            for key in ('name', 'type'):
                _field(entry, ('topic_metadata', key), str)
            profiles = entry['topic_metadata'].get('offered_qos_profiles') or []
            if not isinstance(profiles, list) or not all(isinstance(p, dict) for p in profiles):
                raise ValueError('topic_metadata.offered_qos_profiles: expected a list of '
                                 'mappings')
        except ValueError as err:
            raise ValueError(f'{where}: {err}') from None
