"""
Message type definitions for a bag: the Jazzy type store, completed from the ament prefixes.

A rosbag2 bag carries the definition of every type it records. rosbags' Jazzy store knows
the common interfaces; :func:`register_type` adds any other type (and each type it refers
to) from its `.msg` file, found the way ROS finds it, so the recorder can record any topic of
the graph. The types an action puts on topics (``pkg/action/Name_FeedbackMessage`` on
``.../_action/feedback``: the goal's id and the feedback) come from its `.action` file, as
rosidl generates them (:func:`action_type_definition`). Pure: no rclpy.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path
from typing import Any, Iterable

from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore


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


#: The parts of an action's `.action` file, in order, by the suffix of their type's name.
_ACTION_PARTS = ('_Goal', '_Result', '_Feedback')
#: The messages rosidl wraps an action's parts in for its topics: suffix -> definition (the
#: part's type is ``{part}``). Only the feedback is a topic's; the status is
#: action_msgs/msg/GoalStatusArray, a message like any other.
_ACTION_WRAPPERS = {'_FeedbackMessage': ('unique_identifier_msgs/UUID goal_id\n'
                                         '{part}_Feedback feedback\n')}


def action_type_definition(text: str, msgtype: str) -> str:
    """
    Return the `.msg` definition of `msgtype`, one type an action generates, from `text`.

    `text` is the action's `.action` file; `msgtype` is ``pkg/action/Name_Goal``, ``_Result``,
    ``_Feedback`` (a section of the file) or ``_FeedbackMessage`` (the feedback topic's
    type: the goal's id and the feedback, as rosidl generates it). ValueError for another.
    """
    base, _, suffix = msgtype.rpartition('_')
    suffix = f'_{suffix}'
    if suffix in _ACTION_WRAPPERS:
        return _ACTION_WRAPPERS[suffix].format(part=base)
    if suffix not in _ACTION_PARTS:
        raise ValueError(f"'{msgtype}' is no type an action generates")
    sections = [[]]
    for line in text.splitlines():
        if line.strip() == '---':
            sections.append([])
        else:
            sections[-1].append(line)
    if len(sections) != len(_ACTION_PARTS):
        raise ValueError(f'{msgtype}: the .action file has {len(sections)} sections, not 3')
    return '\n'.join(sections[_ACTION_PARTS.index(suffix)]) + '\n'


def _definition(name: str) -> str | None:
    """Return the `.msg` text of type `name` from the ament prefixes (None: not found)."""
    package, kind, short = name.split('/', 2)
    if kind == 'msg':
        for share in _share_dirs():
            path = share / package / 'msg' / f'{short}.msg'
            if path.is_file():
                return path.read_text()
    elif kind == 'action':
        action = short.split('_', 1)[0]      # action names are CamelCase, without '_'
        for share in _share_dirs():
            path = share / package / 'action' / f'{action}.action'
            if path.is_file():
                try:
                    return action_type_definition(path.read_text(), name)
                except ValueError:
                    return None
    return None


def register_type(typestore: Any, msgtype: str) -> None:
    """
    Make sure `typestore` knows `msgtype`, with every type it refers to.

    `msgtype` is 'pkg/msg/Name' or a type an action generates ('pkg/action/Name_Feedback',
    ..._FeedbackMessage). Types the Jazzy store lacks are read from
    `share/<pkg>/msg/<Name>.msg` (`share/<pkg>/action/<Name>.action`) of the ament prefixes
    (and this Python's prefix). Raises TypesysError if a definition is not found.
    """
    todo = [msgtype]
    while todo:
        name = todo.pop()
        if name in typestore.fielddefs:
            continue
        text = _definition(name) if name.count('/') == 2 else None
        if text is None:
            raise TypesysError(f"message type '{name}' is unknown (no definition of it in the "
                               'ament prefixes)')
        # Relative field types name messages of the package, in an action's file too.
        package, kind, short = name.split('/', 2)
        types = get_types_from_msg(text, f'{package}/msg/{short}')
        types = {name: types.pop(f'{package}/msg/{short}'), **types}
        typestore.register(types)
        todo.extend(_name_references(types[name]))


def _alias(name: str) -> str:
    """Return `name` spelled as a message ('pkg/action/Name_Feedback' -> 'pkg/msg/...')."""
    package, kind, short = name.split('/', 2)
    return f'{package}/msg/{short}' if kind == 'action' else name


def _aliased(node: Any) -> Any:
    """Return a field's type node with every action type's name spelled as a message's."""
    kind, detail = node
    if kind == Nodetype.NAME:
        return kind, _alias(detail)
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return kind, (_aliased(detail[0]), *detail[1:])
    return node


def message_definition(typestore: Any, msgtype: str) -> str:
    """
    Return the ros2msg text of `msgtype` with every type it refers to, as a bag's schema.

    rosbags writes only 'pkg/msg/Name' types into a definition; an action's types
    ('pkg/action/Name_Feedback') are written under their own names all the same, in the same
    format (the field's type, then each referred type after a ``MSG: <type>`` line), so that
    any ros2msg reader decodes the feedback topic from the bag alone.
    """
    names, todo = [], [msgtype]
    while todo:
        name = todo.pop()
        if name not in names:
            names.append(name)
            todo.extend(_name_references(typestore.fielddefs[name]))
    actions = [name for name in names if name.split('/')[1] == 'action']
    if not actions:
        return typestore.generate_msgdef(msgtype, ros_version=2)[0]
    scratch = get_typestore(Stores.EMPTY)
    scratch.register({_alias(name): (typestore.fielddefs[name][0], [
        (field, _aliased(node)) for field, node in typestore.fielddefs[name][1]])
        for name in names})
    text = scratch.generate_msgdef(_alias(msgtype), ros_version=2)[0]
    for name in actions:      # spelled 'pkg/Name_Feedback' in a definition
        package, _, short = name.split('/', 2)
        text = re.sub(rf'(?<![\w/]){re.escape(package)}/{re.escape(short)}(?!\w)', name, text)
    return text
