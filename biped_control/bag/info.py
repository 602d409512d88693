"""
`biped_bag info`: a bag's summary in the layout of `ros2 bag info`, from its metadata.yaml.

Pure: no rclpy.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

_INDENT = ' ' * 19


def _size(n_bytes: int) -> str:
    size = float(n_bytes)
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if size < 1024 or unit == 'GiB':
            return f'{size:.1f} {unit}' if unit != 'B' else f'{n_bytes} B'
        size /= 1024
    return f'{n_bytes} B'


def _time(nanoseconds: int) -> str:
    seconds, fraction = divmod(int(nanoseconds), 1_000_000_000)
    stamp = time.strftime('%b %d %Y %H:%M:%S', time.gmtime(seconds))
    return f'{stamp}.{fraction:09d} ({seconds}.{fraction:09d})'


def _qos(profile: dict[str, Any]) -> str:
    return (f"{profile.get('reliability', '?')}, {profile.get('durability', '?')}, "
            f"{profile.get('history', '?')} {profile.get('depth', '?')}")


def format_info(directory: Path, information: dict[str, Any]) -> str:
    """Return the `ros2 bag info` text of a bag: files, size, times, counts, types, QoS."""
    files = information.get('relative_file_paths') or []
    size = sum((Path(directory) / name).stat().st_size for name in files
               if (Path(directory) / name).is_file())
    start = information['starting_time']['nanoseconds_since_epoch']
    duration = information['duration']['nanoseconds']
    lines = [f"Files:             {', '.join(files)}",
             f'Bag size:          {_size(size)}',
             f"Storage id:        {information.get('storage_identifier', '')}",
             f"ROS Distro:        {information.get('ros_distro', '')}",
             f'Duration:          {duration / 1e9:.9f}s',
             f'Start:             {_time(start)}',
             f'End:               {_time(start + duration)}',
             f"Messages:          {information['message_count']}"]
    topics = information.get('topics_with_message_count') or []
    for i, entry in enumerate(topics):
        meta = entry['topic_metadata']
        head = 'Topic information: ' if i == 0 else _INDENT
        lines.append(f"{head}Topic: {meta['name']} | Type: {meta['type']} | Count: "
                     f"{entry['message_count']} | Serialization Format: "
                     f"{meta.get('serialization_format', '')}")
        for profile in meta.get('offered_qos_profiles') or []:
            lines.append(f'{_INDENT}  QoS: {_qos(profile)}')
    if not topics:
        lines.append('Topic information: ')
    return '\n'.join(lines)
