"""The nodes' log throttle: per reason, so that one reason never hides another."""

from biped_control.process.throttle import MAX_KEYS, LogThrottle


class Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def error(self, text):
        self.lines.append(text)


def test_each_reason_is_logged_once_per_period():
    now = [0.0]
    log = Log()
    throttle = LogThrottle(log, 1.0, lambda: now[0])
    for _ in range(3):
        throttle.error('refused: expected 10 values, got 3')
        throttle.error('refused: contains NaN or Inf')
    assert log.lines == ['refused: expected 10 values, got 3', 'refused: contains NaN or Inf']
    now[0] = 0.999
    throttle.error('refused: contains NaN or Inf')
    assert len(log.lines) == 2
    now[0] = 1.0
    throttle.error('refused: contains NaN or Inf', key='refused: contains NaN or Inf')
    assert log.lines[-1] == 'refused: contains NaN or Inf' and len(log.lines) == 3


def test_a_key_groups_texts_that_differ():
    log = Log()
    throttle = LogThrottle(log, 1.0, lambda: 0.0)
    throttle.error('no command for 0.100 s', key='silent')
    throttle.error('no command for 0.200 s', key='silent')
    assert log.lines == ['no command for 0.100 s']


def test_memory_is_bounded_and_starts_afresh():
    log = Log()
    throttle = LogThrottle(log, 1.0, lambda: 0.0)
    for i in range(MAX_KEYS + 1):
        throttle.error(f'reason {i}')
    assert len(log.lines) == MAX_KEYS + 1
    throttle.error('reason 0')                 # forgotten when the memory started afresh
    assert log.lines[-1] == 'reason 0'
