"""
The QoS a tool subscribes with to read a topic whatever its publishers offer.

`ros2 topic echo` and `ros2 bag record` adapt their reliability and durability to the
publishers they find; :func:`adapted_policies` is that rule, shared by `topic_echo` and
`bag_recorder`. Profiles are read duck-typed (anything with rclpy's `QoSProfile` attributes
`.reliability.name` and `.durability.name`), so this imports neither rclpy nor rosbags and a
tool that only echoes does not load the bag writer.
"""

from __future__ import annotations

from typing import Any, Sequence


def adapted_policies(offered: Sequence[Any]) -> tuple[str, str, list[str]]:
    """
    Choose the reliability and durability that match every offered profile.

    The rule of `ros2 topic echo` and `ros2 bag record`: RELIABLE only if every publisher
    offers it, else BEST_EFFORT; TRANSIENT_LOCAL only if every publisher offers it, else
    VOLATILE. With no publisher: BEST_EFFORT, VOLATILE (matches any later publisher).
    Returns (reliability name, durability name, warnings about mixed offers).
    """
    if not offered:
        return 'BEST_EFFORT', 'VOLATILE', []
    reliable = sum(p.reliability.name == 'RELIABLE' for p in offered)
    latched = sum(p.durability.name == 'TRANSIENT_LOCAL' for p in offered)
    warnings = []
    if 0 < reliable < len(offered):
        warnings.append('some, but not all, publishers offer RELIABLE: using BEST_EFFORT')
    if 0 < latched < len(offered):
        warnings.append('some, but not all, publishers offer TRANSIENT_LOCAL: using VOLATILE')
    return ('RELIABLE' if reliable == len(offered) else 'BEST_EFFORT',
            'TRANSIENT_LOCAL' if latched == len(offered) else 'VOLATILE', warnings)


def recording_policies(durability: str, offered: Sequence[Any]) -> tuple[str, str, list[str]]:
    """
    Choose a recorder's reliability and durability for a topic whose contract it knows.

    With publishers in the graph, theirs decide (:func:`adapted_policies`: volatile and
    transient-local writers are heard alike, best-effort ones too). With none yet, the
    recorder subscribes before them: RELIABLE and the contract's `durability`
    (TRANSIENT_LOCAL for a latched topic, so that a message latched before the recorder
    matched is recorded; VOLATILE for the streams, which is also what `ros2 topic pub`
    offers). Returns (reliability name, durability name, warnings).
    """
    if offered:
        return adapted_policies(offered)
    return 'RELIABLE', durability, []


def can_hear(reliability: str, durability: str, offered: Any) -> bool:
    """
    Tell whether a reader of `reliability` and `durability` (names) matches profile `offered`.

    DDS's request-offered rule: a RELIABLE reader needs a RELIABLE writer, a TRANSIENT_LOCAL
    reader a TRANSIENT_LOCAL one.
    """
    return ((reliability != 'RELIABLE' or offered.reliability.name == 'RELIABLE')
            and (durability != 'TRANSIENT_LOCAL'
                 or offered.durability.name == 'TRANSIENT_LOCAL'))
