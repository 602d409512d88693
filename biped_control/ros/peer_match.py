"""
The lockstep peer: which process is the other end of the loop, and whether it still lives.

The plant obeys only its controller's commands and the controller answers only its plant's
states, but a recorder or an echo tool reads the same topics and a foreign node may write
them. :class:`PeerMatch` tells the peer (the process that reads what we write *and* writes
what we read) from those by DDS participant, the GUID prefix of the graph's endpoints and of
the writer GID each message comes with, and notices within a liveliness lease that the peer
died; each side holds its lease on a quiet topic of its own (:func:`liveliness_topic`). The
plant takes as its controller only a node of the name it is configured for, and each side
says which peer it chose on a latched topic of its own (:func:`claim_topic`), so that a
second controller of one plant, or a second plant of one controller, knows that its would-be
peer is taken. A :class:`~biped_control.ros.pump.SubscriptionPump` given a peer returns the
peer's messages only.

The lease is on a quiet topic, not on the per-step endpoints: on those Fast DDS renews it
with every sample it delivers, which cost the loop a large share of its rate
(bench/RESULTS.md).
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import Empty, String

from biped_control.contracts.topics import CLAIM, LIVELINESS
from biped_control.process.graceful_stop import STOP
from biped_control.ros.interface import LIVELINESS_LEASE, LIVELINESS_QOS, PLAN_QOS
from biped_control.ros.pump import NeverExecuted
from biped_control.ros.reader_wait import all_matched
from biped_control.ros.writer_take import WriterTake, gid_text, publisher_gid

#: The graph's node name of an endpoint whose node it has not learnt yet.
_UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: Bytes of a GID that name its DDS participant (the GUID prefix).
_PREFIX = 12
#: The claim topics: reliable and latched (depth 1 per writer), so a late reader gets each
#: writer's current claim.
CLAIM_QOS = PLAN_QOS
#: What a side's claim says of the peer it chose, in the log (by the role of that peer).
_CHOSE = {'controller': 'answers', 'plant': 'obeys'}


def liveliness_topic(topic: str, participant: bytes) -> str:
    """
    Return the quiet topic on which the lockstep writer of `topic` of `participant` is leased.

    `topic` is a resolved name (a publisher's ``topic_name``), so the liveliness topics follow
    the per-step topics' namespaces and remappings; one topic per participant, because rmw
    reports how many writers of a topic are alive, not which ones.
    """
    return f'{topic}/{LIVELINESS}/p{participant.hex()}'


def liveliness_writers(node: Node, topic: str) -> int:
    """Return how many lockstep writers of `topic` (resolved) hold a lease, as `node` sees."""
    prefix = f'{topic}/{LIVELINESS}/'
    return sum(node.count_publishers(name) for name, _ in node.get_topic_names_and_types()
               if name.startswith(prefix))


def claim_topic(topic: str) -> str:
    """Return the latched topic on which the lockstep writers of `topic` name their peer."""
    return f'{topic}/{CLAIM}'


def claim_text(participant: bytes | None, name: str) -> str:
    """Return a claim's text: the chosen peer's participant and node name, '' for none."""
    return '' if participant is None else f'{gid_text(participant)} {name}'


def parse_claim(text: str) -> tuple[bytes | None, str]:
    """Return (participant or None, node name) of a claim's text; ValueError if malformed."""
    if not text:
        return None, ''
    participant, _, name = text.partition(' ')
    value = bytes.fromhex(participant.replace('.', ''))
    if len(value) != _PREFIX:
        raise ValueError(f'not a participant: {participant!r}')
    return value, name


def _participant(info: Any) -> bytes:
    """Return the DDS participant of a graph endpoint: the 12-byte prefix of its GUID."""
    return bytes(info.endpoint_gid[:_PREFIX])


def _node(info: Any) -> str | None:
    """Return the full name of a graph endpoint's node, None while the graph does not know it."""
    if info.node_name == _UNKNOWN_NODE:
        return None
    namespace = info.node_namespace.rstrip('/')
    return f'{namespace}/{info.node_name}'


def _ignore(_message: object) -> None:
    """Drop a message: the callback of a subscription only taken from directly (never run)."""


#: A peer heard from this recently [s, monotonic] is alive, whatever its lease says
#: (:meth:`PeerMatch._not_alive`): half a lease, so that a dead peer is still noticed within a
#: lease of its death.
HEARD_ALIVE = 0.5 * LIVELINESS_LEASE


class _Lease:
    """
    The liveliness of one participant's lockstep writer, read on a reader of its own topic.

    Fast DDS reports a writer alive from its first renewal, which it sends one announcement
    period (2/3 of the lease) after it starts or after this reader matched it, and not alive
    one lease after its last one; a writer that counts as neither (killed before its first
    renewal) is taken as not alive once this reader has matched it for a lease. That time
    runs from the match, not from this reader's creation: the reader is created as soon as
    the participant shows as a would-be peer, and on a loaded machine its liveliness writer
    can be discovered (and matched) later; counted from the creation, a live peer whose
    writer was matched more than a third of a lease late would be taken as not alive before
    its first renewal could come. A
    participant with no writer on the topic makes no leases (a controller or plant of one's
    own): only the graph tells when it is gone.
    """

    def __init__(self, node: Node, topic: str) -> None:
        """Read the lease on `topic` (a :func:`liveliness_topic`) of `node`."""
        from rclpy.event_handler import QoSSubscriptionEventType
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        self._node = node
        self._reader = node.create_subscription(Empty, topic, _ignore, LIVELINESS_QOS,
                                                callback_group=NeverExecuted())
        with self._reader.handle:
            self._event = _rclpy.EventHandle(
                self._reader.handle,
                QoSSubscriptionEventType.RCL_SUBSCRIPTION_LIVELINESS_CHANGED)
        self._created = time.monotonic()
        self._matched: float | None = None      # monotonic [s]: first seen matched

    def alive(self, now: float) -> bool:
        """Tell whether the writer is alive at `now` (monotonic [s])."""
        with self._reader.handle:
            status = self._event.take_event()
        if status is not None and status.alive_count > 0:
            return True
        if status is not None and status.not_alive_count > 0:
            return False
        if self._matched is None and self._reader.get_publisher_count() > 0:
            self._matched = now
        since = self._created if self._matched is None else self._matched
        return (now - since <= LIVELINESS_LEASE
                or self._node.count_publishers(self._reader.topic_name) == 0)

    def destroy(self) -> None:
        """Release the event and the reader."""
        self._event.destroy_when_not_in_use()
        self._node.destroy_subscription(self._reader)


class PeerMatch:
    """
    Tell the lockstep peer from every other endpoint, and notice within a lease that it died.

    The peer is the process that reads what `writer` publishes and publishes what `reader`
    takes: for the plant, its controller; for the controller, its plant. A reader of
    `writer`'s topic is not necessarily the peer (`bag_recorder` and `topic_echo` read the
    same topics), and a writer of `reader`'s topic is not either (a foreign node publishing
    commands, a fake plant publishing states). Processes are told apart by their DDS
    participant, not by node name: the graph reports endpoints whose node it has not learnt
    yet under one placeholder name, and two processes may run nodes of one name.

    - Candidates: participants that read `writer`'s topic and write `reader`'s; with `name`,
      only those whose writer of `reader`'s topic belongs to the node of that full name (a
      node the graph has not named yet is no candidate). Among new candidates the one first
      seen in the graph is chosen (the smallest GID prefix among those seen together):
      whoever comes first.
    - Claims: each side publishes the peer it chose on the claim topic of `writer`'s topic
      (:func:`claim_topic`, latched) and reads the claims on `reader`'s. A candidate that
      claims another process is taken (:attr:`taken`): a second controller of one plant
      stands by, a second plant of one controller waits, each saying so. A candidate with a
      claim writer whose claim has not arrived yet is no candidate until it does; one without
      a claim writer (a controller or plant of one's own) is free. The peer stays the peer
      while its claim is on its way: a starting process's claim writer shows in the graph
      just after the endpoints it was chosen by, and dropping it then, as "unknown", said
      "plant ... lost: its liveliness lease ran out" 10-25 ms after choosing a plant that
      was still starting (in 1-2 of 20 runs beside two busy loops).
    - :meth:`__call__`: the peer is matched both ways, so a message sent now reaches it
      (every reader of the same type that the graph knows must be matched by `writer`, and
      every such writer of the peer's topic by `reader`: the loop's readers are volatile,
      and a state sent before the controller's reader matched would stall lockstep at step
      0), and it claims this process (or makes no claims), by
      :func:`~biped_control.ros.reader_wait.all_matched`. Endpoints whose QoS can never
      match (a transient-local reader of the volatile states) are left out: counted, one
      held a plant's controller unmatched for as long as it was in the graph (the plant
      then ran lone after its controller_wait). Once matched both ways, the peer stays
      matched while it is the peer: a reader that joins later (a `ros2 topic echo`, a
      recorder) is not the peer's, and counting it until it matched made a loaded plant
      whose controller was late by a command_timeout take the controller for gone ("no
      controller matched" as an echo started).
    - :meth:`accepts`: a message taken from `reader`
      (:class:`~biped_control.ros.pump.SubscriptionPump`) comes from the peer, by the writer
      GID it came with (:class:`~biped_control.ros.writer_take.WriterTake`), whose first 12
      bytes name the writer's participant. A foreign writer gets one warning naming its
      node (a taken candidate none: it is reported as taken); its messages are dropped and
      handed to `on_foreign`.
    - Liveliness: each peer holds a writer with a short lease
      (:data:`~biped_control.ros.interface.LIVELINESS_QOS`) on a quiet topic of its own, of
      its per-step writer's topic and its participant (:func:`liveliness_topic`), and reads
      the lease of every would-be peer on that one's topic (:class:`_Lease`); nothing is
      published there. Fast DDS renews the lease by itself while the process lives. One
      topic per participant, because rmw counts the writers alive and not alive on a topic,
      not which ones they are: on one topic per side, a second controller killed next to
      the pipeline counted against the first controller's plant, and a standby controller
      or a waiting plant, which never publish, were taken for the dead one when the peer
      died. A killed peer's endpoints stay in the graph until its participant's lease ends
      (about 20 s), but its liveliness writer is reported not alive one lease after its last
      renewal: from then on it is no longer the peer. A stopped process (SIGSTOP, a
      debugger) renews nothing either: it is lost the same way, and chosen again when it
      resumes. A writer is counted alive only from its first renewal, which Fast DDS sends
      one announcement period (2/3 of the lease) after it starts or after the reader
      matched it, so a peer killed right after it matched is never reported not alive: a
      writer that counts neither as alive nor as not alive is taken as not alive once its
      reader here has matched it for a lease (a live one has renewed by then; see
      :class:`_Lease` for why not a lease after the reader's creation).

    The peer, once chosen, stays the peer while a writer of it is alive, in the graph and
    not claiming another process, so a second node of the same kind is foreign. Asking the
    graph walks every endpoint it knows, too slow for every step, so while the match counts
    stay the same the answer is reused for up to REFRESH seconds.
    """

    REFRESH = 0.02     # s (wall)
    _NAME_WAIT = 1.0   # s (wall), wait this long for a foreign writer's node name to warn

    def __init__(self, node: Node, writer: Any, reader: Any, role: str,
                 settle: float = 0.0, name: str | None = None,
                 on_foreign: Callable[[bytes, str | None], None] | None = None) -> None:
        """
        Watch `writer` and `reader` of `node`; `role` names the peer in the log ("controller").

        `settle` [s, wall]: while there is no peer, how long :meth:`accepts` waits for the
        graph to show a new writer as the peer before it drops its first message (the
        controller's first state may come before the plant's command reader is known).
        `name`: the full node name the peer must have (None: any). `on_foreign(gid, node
        name or None)` is called for every message dropped as not the peer's.
        """
        self._node, self._writer, self._reader = node, writer, reader
        self._role, self._settle, self._wanted = role, settle, name
        self._on_foreign = on_foreign
        #: This process's DDS participant (the GUID prefix of its writers).
        self.me = publisher_gid(writer)[:_PREFIX]
        self._alive_writer = node.create_publisher(
            Empty, liveliness_topic(writer.topic_name, self.me), LIVELINESS_QOS)
        #: Participant: the lease of its writer, for every would-be peer in the graph.
        self._leases: dict[bytes, _Lease] = {}
        self._claim_writer = node.create_publisher(String, claim_topic(writer.topic_name),
                                                   CLAIM_QOS)
        self._claim_reader = node.create_subscription(
            String, claim_topic(reader.topic_name), _ignore, CLAIM_QOS, raw=True,
            callback_group=NeverExecuted())
        self._claim_take = WriterTake(self._claim_reader)
        self._counts: tuple[int, int] | None = None
        self._checked = -math.inf
        self._ready = False
        #: The peer's DDS participant (GUID prefix), None without a peer.
        self.peer: bytes | None = None
        #: Candidates claiming another process: participant -> (its peer, that peer's name).
        self.taken: dict[bytes, tuple[bytes, str]] = {}
        self._names: dict[bytes, str] = {}
        #: Participant: monotonic time it was first seen writing `reader`'s topic.
        self._seen: dict[bytes, float] = {}
        self._first_heard: dict[bytes, float] = {}
        #: Monotonic time of the peer's newest message that :meth:`accepts` saw.
        self._peer_heard = -math.inf
        self._warned: set[bytes] = set()
        self._settled: set[bytes] = set()
        self._candidates: set[bytes] = set()    # participants that read `writer`'s topic
        #: Participant: (the participant it claims, None for none; that peer's node name).
        self._claims: dict[bytes, tuple[bytes | None, str]] = {}
        self._claimants: set[bytes] = set()     # participants with a claim writer
        self._lost = False
        self._publish_claim()

    def __call__(self) -> bool:
        """
        Return True when the peer is alive, matched both ways and claims this process.

        After the peer was lost (even if it came back since), the next call answers False
        once: the plant then runs its protocol for a controller that left and one that came
        (it holds and publishes its state again, or runs lone, drains and starts lockstep
        from a fresh state), which also covers a message of the peer dropped while it was
        taken as not alive.
        """
        self._refresh()
        if self._lost:
            self._lost = False
            return False
        return self.peer is not None and self._ready and self._claims_me(self.peer)

    @property
    def peer_name(self) -> str | None:
        """The peer's node name (its participant in hex while unknown), None without a peer."""
        return None if self.peer is None else self._name(self.peer)

    def name_of(self, key: bytes) -> str:
        """Return the node name of a writer GID or participant, else the bytes in hex."""
        return self._name(key)

    def knows_name(self, key: bytes) -> bool:
        """Tell whether the node name of a writer GID or participant is known yet."""
        return key in self._names

    def accepts(self, gid: bytes) -> bool:
        """Tell whether a message from writer `gid` comes from the peer (else drop it)."""
        now = time.monotonic()
        participant = gid[:_PREFIX]
        if participant == self.peer:
            self._peer_heard = now
            return True
        self._refresh()
        if participant != self.peer and self._may_become_peer(participant):
            self._refresh(force=True)       # a message proves its writer alive
        if (self.peer is None and gid not in self._settled and self._settle > 0.0
                and participant not in self.taken):
            self._settled.add(gid)
            deadline = now + self._settle
            while not STOP.is_set() and time.monotonic() < deadline and (
                    self.peer is None or (self.peer == participant and not self._ready)
                    ) and participant not in self.taken:
                time.sleep(0.001)
                self._refresh(force=True)
        if participant == self.peer:
            self._peer_heard = now
            return True
        if self._on_foreign is not None:
            self._on_foreign(gid, self._names.get(gid))
        first = self._first_heard.setdefault(gid, now)
        if self._unsaid(participant) and gid not in self._warned and (
                gid in self._names or now - first > self._NAME_WAIT):
            self._warned.add(gid)
            name = self._names.get(gid, 'a node the graph does not know yet')
            peer = 'none matched' if self.peer is None else f'it is {self._name(self.peer)}'
            wanted = '' if self._wanted is None else f', the one named {self._wanted}'
            self._node.get_logger().warning(
                f'ignoring {self._reader.topic_name} from {name} (writer {gid_text(gid)}): '
                f'not the matched {self._role} ({peer}{wanted})')
        return False

    def _unsaid(self, participant: bytes) -> bool:
        """
        Tell whether a writer of `participant` is foreign and to be named as such.

        Not when it is taken (a standby, a controller busy with another plant: that is
        reported as such) nor while its claim is still on its way (it may be either).
        """
        return participant not in self.taken and self._claim_of(participant) != 'unknown'

    def _may_become_peer(self, participant: bytes) -> bool:
        """Tell whether `participant` reads our topic, has the name wanted and is not taken."""
        return (participant in self._candidates and participant not in self.taken
                and (self._wanted is None or self._names.get(participant) == self._wanted))

    def _refresh(self, force: bool = False) -> None:
        counts = (self._writer.get_subscription_count(), self._reader.get_publisher_count())
        now = time.monotonic()
        if force or counts != self._counts or now - self._checked > self.REFRESH:
            self._counts, self._checked = counts, now
            self._ask_graph()

    def _ask_graph(self) -> None:
        node = self._node
        confirm = not self._ready
        out, readers = all_matched(node, self._writer, writer=True, confirm=confirm)
        into, writers = all_matched(node, self._reader, writer=False, confirm=confirm)
        matched = out and into
        now = time.monotonic()
        for info in writers:
            self._seen.setdefault(_participant(info), now)
            name = _node(info)
            if name is not None:
                self._names[bytes(info.endpoint_gid)] = name
                self._names[_participant(info)] = name
        self._read_claims()
        self._candidates = reading = {_participant(info) for info in readers}
        present = {_participant(info) for info in writers}
        named = {participant for participant in present & reading
                 if self._wanted is None or self._names.get(participant) == self._wanted}
        named -= self._not_alive(named, now)
        claims = {participant: self._claim_of(participant) for participant in named}
        self.taken = {participant: self._claims[participant] for participant in named
                      if claims[participant] == 'other'}
        alive = sorted((participant for participant in named
                        if claims[participant] in ('me', 'free')
                        or (participant == self.peer and claims[participant] == 'unknown')),
                       key=lambda participant: (self._seen[participant], participant))
        if self.peer in alive:
            self._ready = self._ready or matched    # once matched, the peer stays matched
            return
        if self.peer is not None:
            self._lose(present, claims.get(self.peer))
        self.peer = alive[0] if alive else None
        self._ready = matched
        self._publish_claim()
        if self.peer is not None:
            node.get_logger().info(f'{self._role}: {self._name(self.peer)} (participant '
                                   f'{gid_text(self.peer)})')

    def _lose(self, present: set[bytes], claim: str | None) -> None:
        """Say why the peer is no longer the peer; the next :meth:`__call__` answers False."""
        if self.peer not in present:
            reason = 'it left the graph'
        elif claim == 'other':
            other = self._claims[self.peer][1]
            reason = f'it {_CHOSE[self._role]} {other or "another process"} now'
        else:
            reason = 'its liveliness lease ran out'
        self._node.get_logger().warning(f'{self._role} {self._name(self.peer)} lost: {reason}')
        self._lost = True

    def _read_claims(self) -> None:
        """Take the claims that came (by their writers' participants); note who makes any."""
        while (taken := self._claim_take.take()) is not None:
            data, gid = taken
            try:
                claim = parse_claim(deserialize_message(data, String).data)
            except Exception:       # a foreign writer's malformed claim: it claims nothing
                continue
            self._claims[gid[:_PREFIX]] = claim
        infos = self._node.get_publishers_info_by_topic(self._claim_reader.topic_name)
        self._claimants = {_participant(info) for info in infos} - {self.me}

    def _claim_of(self, participant: bytes) -> str:
        """
        Return what `participant` claims: 'me', 'other', 'free' (none) or 'unknown'.

        'free' too for a participant that makes no claims (no claim writer in the graph);
        'unknown' for one that has a claim writer whose claim has not come yet.
        """
        if participant not in self._claims:
            return 'unknown' if participant in self._claimants else 'free'
        claimed = self._claims[participant][0]
        if claimed is None:
            return 'free'
        return 'me' if claimed == self.me else 'other'

    def _claims_me(self, participant: bytes) -> bool:
        """Tell whether `participant` claims this process, or makes no claims at all."""
        claim = self._claim_of(participant)
        return claim == 'me' or (claim == 'free' and participant not in self._claimants)

    def _publish_claim(self) -> None:
        name = '' if self.peer is None else self._name(self.peer)
        self._claim_writer.publish(String(data=claim_text(self.peer, name)))

    def _name(self, key: bytes) -> str:
        """Return the node name of a writer GID or participant, else the bytes in hex."""
        return self._names.get(key, gid_text(key))

    def _not_alive(self, participants: set[bytes], now: float) -> set[bytes]:
        """
        Return those of `participants` whose lease ran out; follow the leases of these.

        The peer heard from within HEARD_ALIVE is alive whatever its lease says: its
        renewals go out every 2/3 of a lease, so a process starved of the CPU for a third of
        a lease just before one (a second node starting on a loaded machine) lets its lease
        run out while its messages still come (a CI run: the plant's states resumed 19 ms
        after its controller had taken it for dead and turned to another plant). A dead or
        stopped peer is still noticed: within HEARD_ALIVE of its last message, if its lease
        ran out first.
        """
        for participant in self._leases.keys() - participants:
            self._leases.pop(participant).destroy()
        for participant in participants - self._leases.keys():
            self._leases[participant] = _Lease(
                self._node, liveliness_topic(self._reader.topic_name, participant))
        return {participant for participant, lease in self._leases.items()
                if not lease.alive(now)
                and not (participant == self.peer and now - self._peer_heard < HEARD_ALIVE)}

    def destroy(self) -> None:
        """Release the leases and the claims' take buffer (call before the node goes)."""
        for lease in self._leases.values():
            lease.destroy()
        self._leases.clear()
        self._claim_take.destroy()
