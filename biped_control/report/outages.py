"""
The plant's outages in a recorded run, from its `diagnostics` statuses: when, how long, what.

The plant publishes its status (:class:`biped_control.bag.analysis.PlantStatus`) when its loop's
condition or its outage counts change, at most once a second, and once at the end: the
condition says what the loop does (``holding at t = 1.234 s: no answer``, ``passive
dynamics: no controller``, ``lockstep``), the values count every outage of the run so far
(those of its ``run outages:`` log line). :func:`outage_events` turns that sequence into
events, each with its kind, its sim time and its length:

- ``hold``: lockstep waited for its controller with sim time frozen (``no answer`` within
  ``command_timeout``; ``no controller``: its liveliness lease ran out). Its sim time is the
  status's stamp, its length the wall time the counts add (``held_wall_s``); a hold that
  began and ended between two statuses is known only by the counts, between their stamps;
- ``passive``: passive dynamics (zero torque + damping) from one status's stamp to the next
  condition's, its length in steps (``passive_steps``);
- ``late steps`` (realtime: steps without a fresh command), ``stale commands`` (answers to
  another state, dropped), ``foreign writer`` (another writer of `effort_commands`,
  ignored): counted between two statuses.

Pure: no rclpy, no bag reader; the statuses are read by
:func:`biped_control.bag.analysis.read_run`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Sequence

if TYPE_CHECKING:       # the bag reader loads only when a bag is reported
    from biped_control.bag.analysis import PlantStatus

#: The counts of an outage-free run, by the status's value names.
COUNTS = ('holds', 'controller_losses', 'passive_steps', 'late_steps', 'stale_commands',
          'foreign_writers')
#: Fewer answered states than this between two unanswered ones do not end a stretch.
_MERGED = 50
#: At most this many stretches of unanswered states are named in a tracking scope.
_SPANS_NAMED = 4
_HOLDING = 'holding at t = '
_PASSIVE = 'passive dynamics'
#: Counted outages without a condition of their own: value name -> event kind.
_COUNTED = {'late_steps': 'late steps', 'stale_commands': 'stale commands',
            'foreign_writers': 'foreign writer'}


@dataclass(frozen=True)
class Outage:
    """One outage: its kind, sim time span [s], wall length [s] or steps, and what it was."""

    kind: str                   # 'hold', 'passive', 'late steps', 'stale commands', ...
    start_s: float              # s, sim time it began (a hold: the frozen time)
    end_s: float                # s, sim time it ended (a hold: = start_s)
    wall_s: float | None        # s (wall), a hold's length; None for the others
    count: int | None           # steps or messages; None for a hold
    detail: str                 # the plant's condition or what the counts say

    def line(self) -> str:
        """Return one line naming the outage, its time and its length."""
        if self.kind == 'hold':
            return (f'hold at t = {self.start_s:.3f} s for {self.wall_s:.3f} s wall, sim time '
                    f'frozen ({self.detail})')
        span = (f'{self.start_s:.3f} s' if self.end_s == self.start_s else
                f'{self.start_s:.3f}–{self.end_s:.3f} s')
        return f'{self.kind} at t = {span}: {self.count} ({self.detail})'


def unanswered_spans(state_t: Sequence[float], answered_t: Sequence[float]
                     ) -> list[dict[str, Any]]:
    """
    Return the stretches of recorded states the controller did not answer, in order.

    `state_t` (N,) [s] are the recorded states' stamps in order, `answered_t` the stamps
    that have an answer (`desired_joint_states`). Each stretch is {'start_s', 'end_s' (the
    first and last unanswered state's sim time), 'states' (unanswered in it)}: what the
    tracking leaves out, from the bag itself (a status is published at most once a second,
    so it dates a stretch of passive dynamics only to within that). A few answered states
    inside one (fewer than _MERGED: late answers of a controller that resumed) do not split it.
    """
    answered = {round(t * 1e9) for t in answered_t}
    spans: list[dict[str, Any]] = []
    run = _MERGED                   # answered states since the last unanswered one
    for t in state_t:
        if round(t * 1e9) in answered:
            run += 1
            continue
        if run < _MERGED:
            spans[-1]['end_s'] = float(t)
            spans[-1]['states'] += 1
        else:
            spans.append({'start_s': float(t), 'end_s': float(t), 'states': 1})
        run = 0
    return spans


def tracking_scope(outages: dict[str, Any], matched: int, states: int, start: float,
                   end: float, unanswered: Sequence[dict[str, Any]] = ()) -> str | None:
    """
    Say over which steps the tracking was computed when an outage happened (None: none did).

    `outages` is :func:`outage_section`'s; `matched` of `states` recorded states have the
    controller's answer (`desired_joint_states` of their stamp), sim time `start`–`end` [s];
    `unanswered` are the stretches left out (:func:`unanswered_spans`).
    """
    if not outages['any']:
        return None
    text = (f'computed over the {matched} of {states} recorded states that the controller '
            f'answered (sim time {start:.3f}–{end:.3f} s)')
    if states > matched:
        text += f'; {states - matched} states without an answer are left out'
        shown = [f"{span['states']} at t = {span['start_s']:.3f}–{span['end_s']:.3f} s"
                 for span in unanswered[:_SPANS_NAMED]]
        if shown:
            more = len(unanswered) - len(shown)
            text += (' (' + ', '.join(shown) + (f' and {more} more' if more > 0 else '')
                     + ')')
    holds = [e for e in outages['events'] if e['kind'] == 'hold']
    if holds:
        text += ('; sim time was frozen during the hold' + ('s' if len(holds) > 1 else '')
                 + ' at ' + ', '.join(f"t = {e['start_s']:.3f} s ({e['wall_s']:.3f} s wall)"
                                      for e in holds)
                 + ', so no step is missing there')
    return text


def _number(values: dict[str, str], key: str) -> float:
    """Return the value `key` as a number (0 if absent or not a number)."""
    try:
        return float(values.get(key, 0))
    except ValueError:
        return 0.0


class _Reader:
    """Walks the statuses in order and collects the events (see :func:`outage_events`)."""

    def __init__(self) -> None:
        self.events: list[Outage] = []
        self.previous: PlantStatus | None = None
        self.hold: tuple[PlantStatus, float, int, list[str]] | None = None
        self.passive: tuple[PlantStatus, float] | None = None

    def _before(self, key: str) -> float:
        return 0.0 if self.previous is None else _number(self.previous.values, key)

    def take(self, status: PlantStatus) -> None:
        """Account for one status."""
        values, message = status.values, status.message
        holds = _number(values, 'holds')
        if message.startswith(_HOLDING):
            why = message.split(': ', 1)[-1]
            if self.hold is None:
                self.hold = (status, self._before('held_wall_s'),
                             int(self._before('holds')), [why])
            elif why not in self.hold[3]:
                self.hold[3].append(why)
        elif self.hold is not None:
            self._close_hold(values)
        elif holds > self._before('holds'):
            start = self.previous.t if self.previous is not None else status.t
            self.events.append(Outage(
                'hold', start, status.t, _number(values, 'held_wall_s') -
                self._before('held_wall_s'), None,
                f'{int(holds - self._before("holds"))} between the statuses of t = '
                f'{start:.3f} and {status.t:.3f} s'))
        if message.startswith(_PASSIVE):
            if self.passive is None:
                self.passive = (status, self._before('passive_steps'))
        elif self.passive is not None:
            self._close_passive(status)
        for key, kind in _COUNTED.items():
            added = int(_number(values, key) - self._before(key))
            if added > 0:
                self._counted(kind, status, added, values)
        self.previous = status

    def _close_hold(self, values: dict[str, str]) -> None:
        start, held, _, why = self.hold
        self.hold = None
        lost = _number(values, 'controller_losses') > _number(start.values, 'controller_losses')
        detail = ', then '.join(why) + (' (controller lost)' if lost and 'no controller'
                                        not in why else '')
        self.events.append(Outage('hold', start.t, start.t,
                                  _number(values, 'held_wall_s') - held, None, detail))

    def _close_passive(self, status: PlantStatus) -> None:
        start, steps = self.passive
        self.passive = None
        self.events.append(Outage(
            'passive', start.t, status.t,
            None, int(_number(status.values, 'passive_steps') - steps),
            f'{start.message}; steps of zero torque + damping; dated by the status, '
            'published at most once a second'))

    def _counted(self, kind: str, status: PlantStatus, added: int,
                 values: dict[str, str]) -> None:
        start = self.previous.t if self.previous is not None else status.t
        last = self.events[-1] if self.events else None
        if last is not None and last.kind == kind and last.end_s == start:
            self.events[-1] = Outage(kind, last.start_s, status.t, None,
                                     last.count + added, last.detail)
            return
        detail = {'late steps': 'realtime steps without a fresh command: posture held',
                  'stale commands': 'answers to another state than the one in flight, '
                                    'dropped',
                  'foreign writer': 'ignored: '
                                    f"{values.get('foreign_writer_names', 'unknown')}"}[kind]
        self.events.append(Outage(kind, start, status.t, None, added, detail))

    def finish(self) -> None:
        """Close what the last status left open (the bag ended during it)."""
        if self.previous is None:
            return
        if self.hold is not None:
            start, held, _, why = self.hold
            self.hold = None
            self.events.append(Outage(
                'hold', start.t, start.t,
                _number(self.previous.values, 'held_wall_s') - held, None,
                ', then '.join(why) + '; still holding when the bag ends'))
        if self.passive is not None:
            self._close_passive(self.previous)


def outage_events(statuses: Sequence[PlantStatus]) -> list[Outage]:
    """Return the outages the plant's statuses (in log order) show, in order."""
    reader = _Reader()
    for status in statuses:
        reader.take(status)
    reader.finish()
    return reader.events


def outage_totals(statuses: Sequence[PlantStatus]) -> dict[str, Any]:
    """Return the counts of the last status (the run's totals), numbers where they are."""
    if not statuses:
        return {}
    totals: dict[str, Any] = {}
    for key, value in statuses[-1].values.items():
        try:
            number = float(value)
        except ValueError:
            totals[key] = value
            continue
        totals[key] = int(number) if number.is_integer() and '.' not in value else number
    return totals


def outage_section(statuses: Sequence[PlantStatus] | None) -> dict[str, Any]:
    """
    Return the summary's outage section of a run's statuses (None: not recorded).

    ``recorded`` says whether the bag holds `diagnostics`; ``events`` lists
    :func:`outage_events` as dicts (with their ``line``), ``totals`` the last status's
    counts, ``any`` whether any count is not zero.
    """
    if statuses is None:
        return {'recorded': False, 'statuses': 0, 'events': [], 'totals': {}, 'any': False}
    events = outage_events(statuses)
    totals = outage_totals(statuses)
    return {'recorded': True, 'statuses': len(statuses),
            'events': [{**asdict(event), 'line': event.line()} for event in events],
            'totals': totals,
            'any': bool(events) or any(float(totals.get(key, 0) or 0) for key in COUNTS)}


def outage_lines(section: dict[str, Any]) -> list[str]:
    """
    Return report.md's lines of an outage section (:func:`outage_section`), a blank line last.

    Not recorded, none, or a table of the events (kind, sim time, length, what) and the run's
    totals.
    """
    if not section['recorded']:
        return ["Not recorded: the bag has no `diagnostics` (the plant's status and outage "
                'counts; `bag_recorder` records it by default, or name it).', '']
    totals = section['totals']
    if not section['any']:
        return [f"None: the plant's status (`diagnostics`, {section['statuses']} messages) "
                'counts no hold, controller loss, passive step, late step, stale command or '
                'foreign writer in this run.', '']
    lines = ['| outage | sim time [s] | length | what |', '|---|---:|---:|---|']
    for event in section['events']:
        span = (f"{event['start_s']:.3f}" if event['end_s'] == event['start_s'] else
                f"{event['start_s']:.3f}–{event['end_s']:.3f}")
        length = (f"{event['wall_s']:.3f} s wall" if event['kind'] == 'hold' else
                  f"{event['count']}")
        lines.append(f"| {event['kind']} | {span} | {length} | {event['detail']} |")
    lines += ['', "The plant's totals (its `run outages:` line, from the last `diagnostics` "
              f"status): holds {totals.get('holds', 0)} ({totals.get('held_wall_s', 0)} s "
              f"wall, sim time frozen; longest {totals.get('longest_hold_wall_s', 0)} s), "
              f"controller losses {totals.get('controller_losses', 0)}, passive steps "
              f"{totals.get('passive_steps', 0)}, late steps {totals.get('late_steps', 0)}, "
              f"stale commands {totals.get('stale_commands', 0)}, foreign writers "
              f"{totals.get('foreign_writers', 0)}."
              + (' The real-time factor measured from the bag counts the holds\' wall time.'
                 if float(totals.get('held_wall_s', 0) or 0) > 0 else ''), '']
    return lines


def outage_console(section: dict[str, Any]) -> str:
    """Return the terminal's outage line(s) of an outage section."""
    if not section['recorded']:
        return 'Outages: not recorded (no diagnostics in the bag)'
    if not section['any']:
        return 'Outages: none'
    return '\n'.join(['Outages:', *(f"  {event['line']}" for event in section['events'])])
