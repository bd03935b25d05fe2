"""Run budget and cancellation: rvmodel.simulate(p, timeout_s=..., cancel=...), the CLI's --timeout."""

from __future__ import annotations

import threading
import time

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


@pytest.fixture(scope="module", autouse=True)
def compiled():
    rvmodel.simulate(rvmodel.Parameters(slot_clearance_mm=0.02))


def test_timeout_stops_a_slow_run_with_a_clear_message():
    t0 = time.perf_counter()
    with pytest.raises(rvmodel.RunTimeout) as info:
        rvmodel.simulate(rvmodel.Parameters(**SLOW), timeout_s=1.0)
    elapsed = time.perf_counter() - t0
    assert 0.9 < elapsed < 2.5
    msg = str(info.value)
    assert msg.startswith("this case needs more than 1 s; try a smaller clearance")
    assert isinstance(info.value, rvmodel.RunCancelled) and isinstance(info.value, RuntimeError)


def test_cancel_from_another_thread_stops_the_run():
    token = rvmodel.CancelToken()
    assert not token.cancelled and token.flag.dtype == np.int64 and token.flag.shape == (1,)
    threading.Timer(0.5, token.cancel).start()
    t0 = time.perf_counter()
    with pytest.raises(rvmodel.RunCancelled) as info:
        rvmodel.simulate(rvmodel.Parameters(**SLOW), cancel=token)
    assert not isinstance(info.value, rvmodel.RunTimeout)
    assert time.perf_counter() - t0 < 1.5
    assert token.cancelled and token.reason == "cancelled"


def test_a_cancelled_token_stops_before_the_first_step():
    token = rvmodel.CancelToken()
    token.cancel()
    with pytest.raises(rvmodel.RunCancelled):
        rvmodel.simulate(rvmodel.Parameters(), cancel=token)


def test_a_quick_run_within_its_budget_is_unchanged():
    p = rvmodel.Parameters()
    a = rvmodel.simulate(p, timeout_s=30.0)
    b = rvmodel.simulate(p)
    assert a.summary["peak_output_torque_Nm"] == b.summary["peak_output_torque_Nm"]


@pytest.mark.parametrize("bad", [0, -1, float("nan"), "5"])
def test_bad_timeout_is_a_value_error(bad):
    with pytest.raises(ValueError):
        rvmodel.simulate(rvmodel.Parameters(), timeout_s=bad)


def test_cli_timeout_exits_2_with_one_line(capsys):
    args = ["simulate"] + [f"--set={k}={v}" for k, v in SLOW.items()] + ["--timeout", "1"]
    t0 = time.perf_counter()
    assert main(args) == 2
    assert time.perf_counter() - t0 < 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs more than 1 s" in err


def test_cli_bad_timeout_exits_2(capsys):
    assert main(["simulate", "--timeout", "-3"]) == 2
    assert "--timeout" in capsys.readouterr().err
