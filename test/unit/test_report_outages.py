"""
The report's outages from the plant's statuses: the events, their times and lengths, the text.

The statuses are written as the plant publishes them (:meth:`biped_sim.plant_machine.Outages.
values`, the conditions of :class:`~biped_sim.plant_machine.PlantMachine`): the truths are the
counts the plant would have added between them.
"""

from __future__ import annotations

import numpy as np

from biped_control.bag.analysis import PlantStatus
from biped_control.report.outages import (
    outage_console, outage_events, outage_lines, outage_section, tracking_scope,
    unanswered_spans)


def values(holds=0, held=0.0, losses=0, passive=0, late=0, stale=0,
           foreign=()) -> dict[str, str]:
    """Return a status's values as the plant writes them."""
    return {'holds': str(holds), 'held_wall_s': f'{held:.3f}',
            'longest_hold_wall_s': f'{held:.3f}', 'controller_losses': str(losses),
            'passive_steps': str(passive), 'late_steps': str(late),
            'stale_commands': str(stale), 'foreign_writers': str(len(foreign)),
            'foreign_writer_names': ', '.join(foreign) or 'none'}


def status(t: float, message: str, **counts) -> PlantStatus:
    """Return a status of sim time `t` [s] (level WARN while something is wrong)."""
    level = 1 if message.startswith(('holding', 'passive', 'waiting:')) else 0
    return PlantStatus(t, level, message, values(**counts))


START = [status(0.0, 'waiting for a controller and a plan'), status(0.0, 'lockstep')]
END = 'end_time reached at t = 2.000 s'


def test_a_clean_run_has_no_outage_and_says_so():
    section = outage_section([*START, status(2.0, END)])
    assert section['recorded'] and not section['any'] and section['events'] == []
    assert tracking_scope(section, 2001, 2001, 0.0, 2.0) is None
    assert outage_console(section) == 'Outages: none'
    assert outage_lines(section)[0].startswith("None: the plant's status (`diagnostics`, 3")


def test_a_bag_without_diagnostics_says_they_are_not_recorded():
    section = outage_section(None)
    assert not section['recorded'] and not section['any']
    assert outage_lines(section)[0].startswith('Not recorded')
    assert 'not recorded' in outage_console(section)


def test_a_hold_is_at_its_frozen_time_for_the_wall_time_the_counts_add():
    statuses = [*START,
                status(0.5, 'holding at t = 0.500 s: no answer', holds=1, held=1.2),
                status(0.5, 'holding at t = 0.500 s: no controller', holds=1, held=2.2,
                       losses=1),
                status(0.5, 'lockstep', holds=1, held=3.0, losses=1),
                status(2.0, END, holds=1, held=3.0, losses=1)]
    [hold] = outage_events(statuses)
    assert (hold.kind, hold.start_s, hold.end_s, hold.wall_s) == ('hold', 0.5, 0.5, 3.0)
    assert hold.detail == 'no answer, then no controller'
    assert hold.line() == ('hold at t = 0.500 s for 3.000 s wall, sim time frozen (no answer, '
                           'then no controller)')
    section = outage_section(statuses)
    assert section['totals']['holds'] == 1 and section['totals']['held_wall_s'] == 3.0
    scope = tracking_scope(section, 2001, 2001, 0.0, 2.0)
    assert 'the 2001 of 2001 recorded states' in scope and 't = 0.500 s (3.000 s wall)' in scope
    assert '| hold | 0.500 | 3.000 s wall | no answer, then no controller |' in outage_lines(
        section)


def test_holds_between_two_statuses_are_known_by_the_counts():
    statuses = [*START, status(0.8, 'lockstep', holds=2, held=0.4),
                status(2.0, END, holds=2, held=0.4)]
    [hold] = outage_events(statuses)
    assert (hold.kind, hold.start_s, hold.end_s, hold.wall_s) == ('hold', 0.0, 0.8, 0.4)
    assert hold.detail.startswith('2 between the statuses of t = 0.000 and 0.800 s')


def test_passive_dynamics_span_from_its_status_to_the_next_condition():
    statuses = [*START, status(0.5, 'passive dynamics: no controller', losses=1, passive=1),
                status(3.5, 'lockstep', losses=1, passive=3000),
                status(4.0, END, losses=1, passive=3000)]
    [passive] = outage_events(statuses)
    assert (passive.kind, passive.start_s, passive.end_s, passive.count) == (
        'passive', 0.5, 3.5, 3000)
    t = np.arange(4001) * 1e-3
    answered = np.concatenate([t[:500], t[3500:]])
    spans = unanswered_spans(t, answered)
    assert spans == [{'start_s': 0.5, 'end_s': t[3499], 'states': 3000}]
    scope = tracking_scope(outage_section(statuses), 1001, 4001, 0.0, 4.0, spans)
    assert '3000 states without an answer are left out (3000 at t = 0.500–3.499 s)' in scope


def test_a_few_late_answers_do_not_split_a_stretch_without_answers():
    t = np.arange(1000) * 1e-3
    answered = np.concatenate([t[:100], t[300:303], t[600:]])
    assert unanswered_spans(t, answered) == [
        {'start_s': 0.1, 'end_s': t[599], 'states': 497}]
    assert unanswered_spans(t, t) == []


def test_late_steps_of_consecutive_statuses_are_one_stretch():
    statuses = [status(0.0, 'realtime'), status(1.0, 'realtime', late=5),
                status(2.0, 'realtime', late=12), status(3.0, 'realtime', late=12),
                status(4.0, 'realtime', late=13)]
    events = outage_events(statuses)
    assert [(e.kind, e.start_s, e.end_s, e.count) for e in events] == [
        ('late steps', 0.0, 2.0, 12), ('late steps', 3.0, 4.0, 1)]


def test_a_hold_still_going_when_the_bag_ends_is_said_so():
    statuses = [*START, status(0.5, 'holding at t = 0.500 s: no controller', holds=1,
                               held=4.0, losses=1)]
    [hold] = outage_events(statuses)
    assert hold.wall_s == 4.0 and hold.detail.endswith('still holding when the bag ends')


def test_stale_commands_and_foreign_writers_are_named():
    statuses = [*START, status(1.0, 'lockstep', stale=3, foreign=('/impostor (9 messages)',)),
                status(2.0, END, stale=3, foreign=('/impostor (9 messages)',))]
    events = {e.kind: e for e in outage_events(statuses)}
    assert events['stale commands'].count == 3
    assert '/impostor (9 messages)' in events['foreign writer'].detail
