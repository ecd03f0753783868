"""The nodes' spin loop survives a message that rclpy cannot take, and nothing else."""

from __future__ import annotations

import pytest

from wisar_msgs_py.node_common import spin_robustly


class _Context:
    def __init__(self):
        self.up = True

    def ok(self):
        return self.up


def _take_subscription():  # named like rclpy's Executor._take_subscription
    raise RuntimeError("Unable to convert call argument '0' to Python object")


def _callback():
    raise RuntimeError('a bug in a callback')


class _Executor:
    """spin_once runs the next of ``script``: 'take' (rclpy fails to take a message),
    'bug' (a callback raises), 'ok'; the context shuts down when the script ends."""

    def __init__(self, script):
        self.context = _Context()
        self.script = list(script)
        self.turns = 0

    def spin_once(self, timeout_sec=None):
        self.turns += 1
        step = self.script.pop(0)
        if not self.script:
            self.context.up = False
        if step == 'take':
            _take_subscription()
        elif step == 'bug':
            _callback()


def test_a_message_rclpy_cannot_take_is_dropped_with_one_throttled_warning(capsys):
    ex = _Executor(['ok', 'take', 'take', 'ok', 'take', 'ok'])
    assert spin_robustly(ex, label='uav_node') == 3
    assert ex.turns == 6  # it went on spinning to the end
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith('uav_node: dropped a message that rclpy could '
                                               'not take: Unable to convert')


def test_any_other_exception_ends_the_spin():
    ex = _Executor(['ok', 'bug', 'ok'])
    with pytest.raises(RuntimeError, match='a bug in a callback'):
        spin_robustly(ex)
    assert ex.turns == 2


def test_spin_until_a_condition():
    ex = _Executor(['ok'] * 10)
    assert spin_robustly(ex, until=lambda: ex.turns >= 4) == 0
    assert ex.turns == 4
