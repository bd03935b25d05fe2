"""Run budget and cancellation: rvmodel.simulate(p, timeout_s=..., cancel=...), the CLI's --timeout.

No clock is asserted on: the budget's timer is watched (its interval, its reason) and the
SLOW case, which runs for minutes if nothing stops it, must end in RunTimeout/RunCancelled.
A run that is not stopped hangs and fails by the pytest-timeout mark (HANG_S).
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

import rvmodel
from rvmodel.cli import main

#: Values the dashboard accepts that take minutes per run (182 s measured on the old main).
SLOW = dict(
    slot_clearance_mm=0.2,
    rotor_inertia_kgm2=1e-9,
    cylinder_inertia_kgm2=1e-9,
    speed_rpm=60.0,
    inlet_pressure_bar_g=8.0,
)


#: Per-test limit (s) of the tests that start the SLOW case: a hang guard, not a measure of
#: speed (the SLOW case needs minutes; stopped, it ends within a step of its flag).
HANG_S = 300


class _Threading:
    """Stands in for the solver's ``threading``: records each Timer it makes (real timers)."""

    def __init__(self):
        self.made = []

    def Timer(self, interval, function, args=None, kwargs=None):  # noqa: N802 (threading's name)
        timer = threading.Timer(interval, function, args, kwargs)
        self.made.append((interval, tuple(args or ()), timer))
        return timer


@pytest.fixture
def timers(monkeypatch):
    """(interval s, args, Timer) of every threading.Timer the solver starts in the test."""
    from rvmodel import solver

    fake = _Threading()
    monkeypatch.setattr(solver, "threading", fake)
    return fake.made


@pytest.fixture(scope="module", autouse=True)
def compiled():
    rvmodel.simulate(rvmodel.Parameters(slot_clearance_mm=0.02))


@pytest.mark.timeout(HANG_S)
def test_timeout_stops_a_slow_run_with_a_clear_message(timers):
    with pytest.raises(rvmodel.RunTimeout) as info:
        rvmodel.simulate(rvmodel.Parameters(**SLOW), timeout_s=1.0)
    assert [t[:2] for t in timers] == [(1.0, ("timeout",))]  # the budget's timer, armed with the budget
    assert info.value.timeout_s == 1.0
    msg = str(info.value)
    assert msg.startswith("this case needs more than 1 s; try a smaller clearance")
    assert isinstance(info.value, rvmodel.RunCancelled) and isinstance(info.value, RuntimeError)


@pytest.mark.timeout(HANG_S)
def test_cancel_from_another_thread_stops_the_run(timers):
    token = rvmodel.CancelToken()
    assert not token.cancelled and token.flag.dtype == np.int64 and token.flag.shape == (1,)
    threading.Timer(0.5, token.cancel).start()
    with pytest.raises(rvmodel.RunCancelled) as info:
        rvmodel.simulate(rvmodel.Parameters(**SLOW), cancel=token)
    assert not isinstance(info.value, rvmodel.RunTimeout)
    assert timers == []  # no budget was set
    assert token.cancelled and token.reason == "cancelled"


def test_a_cancelled_token_stops_before_the_first_step():
    token = rvmodel.CancelToken()
    token.cancel()
    with pytest.raises(rvmodel.RunCancelled):
        rvmodel.simulate(rvmodel.Parameters(), cancel=token)


def test_a_quick_run_within_its_budget_is_unchanged(timers):
    p = rvmodel.Parameters()
    a = rvmodel.simulate(p, timeout_s=30.0)
    assert len(timers) == 1 and timers[0][2].finished.is_set()  # the timer is stopped with the run
    b = rvmodel.simulate(p)
    assert a.summary["peak_output_torque_Nm"] == b.summary["peak_output_torque_Nm"]


@pytest.mark.parametrize("bad", [0, -1, float("nan"), "5"])
def test_bad_timeout_is_a_value_error(bad):
    with pytest.raises(ValueError):
        rvmodel.simulate(rvmodel.Parameters(), timeout_s=bad)


@pytest.mark.timeout(HANG_S)
def test_cli_timeout_exits_2_with_one_line(capsys, timers):
    args = ["simulate"] + [f"--set={k}={v}" for k, v in SLOW.items()] + ["--timeout", "1"]
    assert main(args) == 2
    assert [t[:2] for t in timers] == [(1.0, ("timeout",))]
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs more than 1 s" in err


def test_cli_bad_timeout_exits_2(capsys):
    assert main(["simulate", "--timeout", "-3"]) == 2
    assert "--timeout" in capsys.readouterr().err
