"""
Message type definitions for a bag: the Jazzy type store, completed from the ament prefixes.

A rosbag2 bag carries the definition of every type it records. rosbags' Jazzy store knows
the common interfaces; :func:`register_type` adds any other type (and each type it refers
to) from its `.msg` file, found the way ROS finds it, so the recorder can record any topic of
the graph. Pure: no rclpy.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any, Iterable

from rosbags.interfaces import Nodetype
from rosbags.typesys import TypesysError, get_types_from_msg


def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return [Path(p) / 'share' for p in (*prefixes, sys.prefix)]


def _name_references(fielddefs: Any) -> Iterable[str]:
    """Names of the message types the fields of one message refer to."""
    def walk(node: Any) -> Iterable[str]:
        kind, detail = node
        if kind == Nodetype.NAME:
            yield detail
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            yield from walk(detail[0])
    for _, node in fielddefs[1]:
        yield from walk(node)


def register_type(typestore: Any, msgtype: str) -> None:
    """
    Make sure `typestore` knows `msgtype` ('pkg/msg/Name'), with every type it refers to.

    Types the Jazzy store lacks are read from `share/<pkg>/msg/<Name>.msg` of the ament
    prefixes (and this Python's prefix). Raises TypesysError if a definition is not found.
    """
    todo = [msgtype]
    while todo:
        name = todo.pop()
        if name in typestore.fielddefs:
            continue
        package, _, short = name.partition('/msg/')
        for share in _share_dirs():
            path = share / package / 'msg' / f'{short}.msg'
            if path.is_file():
                types = get_types_from_msg(path.read_text(), name)
                typestore.register(types)
                todo.extend(_name_references(types[name]))
                break
        else:
            raise TypesysError(f"message type '{name}' is unknown (no {package}/msg/{short}.msg"
                               f' in the ament prefixes)')
