"""
The plant's outages driven without DDS: stale answers, a lost controller, waiting, counting.

The machine of :mod:`biped_sim.plant_machine` over a real MuJoCo plant with a clock of the
test's own (the rig of test_plant_machine.py). Truths: DESIGN.md's authority rules (a
command answering another state than the one in flight is never applied; in lockstep a lost
controller freezes sim time unless ``controller_loss: passive``), the passive torque
-damping * qd, and the wall time the test's clock says passed.
"""

from __future__ import annotations

import numpy as np
from test_plant_machine import N, Q0, Rig

from biped_sim.plant_machine import WAIT_LOG_PERIOD, Outages, Phase

DT_NS = 1_000_000


def test_a_command_answering_another_state_is_dropped_counted_and_warned_once():
    rig = Rig()
    rig.start(Q0)
    rig.machine.command(np.full(N, 0.1), answers=0)
    assert rig.machine.k == 1
    for _ in range(5):                              # the answer to state 0, again: stale
        rig.machine.command(np.full(N, 9.0), answers=0)
    rig.machine.command(np.full(N, 9.0), answers=7 * DT_NS)     # a state not yet published
    assert rig.machine.k == 1 and len(rig.out.states) == 2, 'a stale command was applied'
    rig.machine.command(np.full(N, 0.2), answers=DT_NS)
    assert rig.machine.k == 2
    np.testing.assert_array_equal(rig.out.states[-1][3], np.full(N, 0.2))
    assert rig.machine.outages.stale == 6
    warnings = [text for level, text in rig.log.lines if 'dropped a command' in text]
    assert warnings == ['dropped a command answering the state of t = 0.000 s: the state in '
                        'flight is t = 0.001 s (1 stale commands so far)'], 'not throttled'


def test_a_command_that_does_not_say_what_it_answers_answers_the_state_in_flight():
    rig = Rig()
    rig.start(Q0)
    rig.machine.command(np.full(N, 0.1))
    rig.machine.command(np.full(N, 0.2))
    assert rig.machine.k == 2 and rig.machine.outages.stale == 0


def test_a_lost_controller_freezes_lockstep_and_the_next_one_gets_the_state_again():
    rig = Rig()
    rig.start(Q0)
    rig.machine.command(np.zeros(N), answers=0)
    rig.matched = False
    for _ in range(100):                            # 5 s of watchdog periods
        rig.clock.now += rig.config.command_timeout
        rig.machine.watchdog()
    assert rig.machine.phase is Phase.LOCKSTEP and rig.machine.k == 1
    assert len(rig.out.states) == 2, 'the plant stepped without its controller'
    assert rig.out.watchdog and not rig.out.pacing
    text = rig.log.text()
    assert text.count('no controller: holding at t = 0.001 s, sim time frozen') == 1, text
    assert 'passive' not in text
    assert rig.machine.outages.losses == 1
    assert rig.machine.outages.condition == ('warn', 'holding at t = 0.001 s: no controller')
    rig.matched = True
    rig.clock.now += rig.config.command_timeout
    rig.machine.watchdog()
    assert [stamp for stamp, *_ in rig.out.states] == [0, DT_NS, DT_NS], 'not published again'
    assert 'controller matched: lockstep again after 5.00 s, from t = 0.001 s' in rig.log.text()
    rig.machine.command(np.full(N, 0.3), answers=DT_NS)
    assert rig.machine.k == 2
    outages = rig.machine.outages
    assert outages.holds == 1 and abs(outages.held - 5.05) < 1e-9, outages.held
    assert outages.condition == ('ok', 'lockstep')
    assert rig.machine.outage_summary().startswith(
        'holds 1 (5.050 s wall, sim time frozen; longest 5.050 s), controller losses 1, '
        'passive steps 0')


def test_the_holding_line_comes_once_and_then_once_a_minute():
    rig = Rig()
    rig.start()
    rig.machine.command(np.zeros(N))
    for _ in range(int(2.5 * WAIT_LOG_PERIOD / rig.config.command_timeout)):
        rig.clock.now += rig.config.command_timeout
        rig.machine.watchdog()
    assert rig.log.text().count('holding at t = 0.001 s, sim time frozen') == 3
    assert rig.machine.k == 1
    assert abs(rig.machine.ongoing_hold() - 2.5 * WAIT_LOG_PERIOD) < 1e-6
    assert 'holds 1 (150.000 s wall' in rig.machine.outage_summary()


def test_every_hold_is_said_once_even_one_soon_after_another():
    rig = Rig()
    rig.start()
    for k in range(3):
        rig.machine.command(np.zeros(N), answers=k * DT_NS)
        for _ in range(3):
            rig.clock.now += rig.config.command_timeout
            rig.machine.watchdog()
    assert rig.log.text().count('holding at t = ') == 3
    assert rig.machine.outages.holds == 2, 'the third is going on'


def test_controller_loss_passive_runs_the_passive_dynamics_and_counts_them():
    rig = Rig(controller_loss='passive')
    rig.start(Q0)
    rig.machine.command(np.zeros(N), answers=0)
    rig.matched = False
    rig.clock.now += rig.config.command_timeout
    rig.machine.watchdog()
    assert rig.machine.phase is Phase.LONE and rig.out.pacing
    rig.clock.now += 0.010
    rig.machine.pace()
    for before, after in zip(rig.out.states[1:-1], rig.out.states[2:]):
        np.testing.assert_array_equal(after[3], -rig.config.timeout_damping * before[2])
    assert rig.machine.outages.passive_steps == 10 and rig.machine.outages.losses == 1


def test_a_plant_whose_controller_answers_another_plant_waits_past_controller_wait():
    busy = {'text': '/computed_torque_controller answers another plant (/mujoco_plant)'}
    rig = Rig()
    rig.machine._busy = lambda: busy['text']
    rig.matched = False
    rig.machine.plan(Q0)
    for _ in range(int(1.5 * WAIT_LOG_PERIOD / 0.01)):
        rig.clock.now += 0.01
        assert not rig.machine.startup_tick(), 'started without its controller'
    assert rig.out.states == []
    assert rig.log.text().count('waiting: /computed_torque_controller answers another plant '
                                '(/mujoco_plant); this plant starts once it is free') == 2
    busy['text'], rig.matched = None, True
    assert rig.machine.startup_tick() and rig.machine.phase is Phase.LOCKSTEP


def test_realtime_counts_the_late_steps_and_says_hold_released_once_a_second():
    rig = Rig(mode='realtime')
    rig.start(Q0)
    rig.machine.publish()
    for _ in range(100):                    # fresh, then older than command_age: the hold
        rig.machine.accept(np.zeros(N))
        assert rig.machine.realtime_step()
        rig.clock.now += 2 * rig.config.command_age
        assert rig.machine.realtime_step()
    assert rig.machine.outages.late_steps == 100
    released = [text for _, text in rig.log.lines if 'hold released' in text]
    assert len(released) == 1, released


def test_realtime_with_controller_loss_passive_runs_passive_without_a_controller():
    rig = Rig(mode='realtime', controller_loss='passive')
    rig.matched = False
    rig.start(Q0)
    rig.machine.publish()
    rig.clock.now += 2 * rig.config.command_timeout
    for _ in range(5):
        assert rig.machine.realtime_step()
    for before, after in zip(rig.out.states[:-1], rig.out.states[1:]):
        np.testing.assert_array_equal(after[3], -rig.config.timeout_damping * before[2])
    assert rig.machine.outages.passive_steps == 5


def test_the_outage_line_names_the_foreign_writers_and_every_count():
    outages = Outages()
    version = outages.version
    outages.foreign_message('01.0f', None)
    outages.foreign_message('01.0f', '/impostor')
    outages.foreign_message('01.10', None)
    outages.count('stale')
    assert outages.version > version
    assert outages.line() == (
        'holds 0 (0.000 s wall, sim time frozen; longest 0.000 s), controller losses 0, '
        'passive steps 0, late steps 0, stale commands 1, foreign writers 2 (/impostor (2 '
        'messages), 01.10 (1 messages))')
    assert outages.values()['foreign_writers'] == '2'


def test_a_lone_plant_catching_up_past_end_time_ends_once():
    rig = Rig(end_time=0.005)
    rig.matched = False
    rig.start()
    rig.clock.now += 0.2                    # 200 steps due, 5 to go
    rig.machine.pace()
    assert rig.machine.phase is Phase.ENDED and rig.machine.k == 5
    assert rig.log.text().count('end_time reached') == 1
    assert rig.machine.outages.passive_steps == 5


def test_realtime_counts_no_step_at_end_time():
    """The deadline after the last step ends the run: it is not counted as a step applied."""
    rig = Rig(mode='realtime', end_time=0.010)
    rig.start(Q0)
    rig.machine.publish()
    machine = rig.machine
    for _ in range(11):                     # ten steps, then the deadline that ends the run
        machine.accept(np.zeros(N), answers=machine.k * DT_NS)
        assert machine.realtime_step()
    assert machine.phase is Phase.ENDED and machine.k == 10
    assert not machine.realtime_step()      # ended: nothing steps any more
    assert (machine.realtime.fresh, machine.realtime.older, machine.realtime.held) == (10, 0, 0)
    assert rig.log.text().count('end_time reached') == 1


def test_realtime_counts_fresh_older_and_held_steps_for_the_run_summary():
    rig = Rig(mode='realtime')
    rig.start(Q0)
    rig.machine.publish()
    machine = rig.machine
    assert machine.realtime.line() is None           # before the controller's first answer
    for _ in range(50):                              # the answer to the state in hand
        machine.accept(np.zeros(N), answers=machine.k * DT_NS)
        assert machine.realtime_step()
    for age, steps in ((1, 20), (2, 6), (5, 4)):     # the answers to older states
        for _ in range(steps):
            machine.accept(np.zeros(N), answers=(machine.k - age) * DT_NS)
            assert machine.realtime_step()
    machine.accept(np.zeros(N))                      # a command that does not say
    assert machine.realtime_step()
    rig.clock.now += 2 * rig.config.command_age      # then nothing usable: held
    for _ in range(19):
        assert machine.realtime_step()
    counts = machine.realtime
    assert (counts.fresh, counts.older, counts.held) == (50, 31, 19)
    assert counts.by_age == [50, 20, 6, 4] and counts.unlabelled == 1
    assert machine.outages.late_steps == 19
    assert counts.line() == ('50.0 % of 100 steps with a fresh command (the answer to the '
                             'state just before), 31 with an older answer, 19 held without a '
                             'command; by the age of the state answered (0, 1, 2, 3+ steps): '
                             '50.0, 20.0, 6.0, 4.0 %, unlabelled 1')
