"""The benchmark's speed probe (rvmodel.bench.speed_probe_s) measures its own work."""

from __future__ import annotations

from rvmodel.bench import speed_probe_s


def test_the_speed_probe_grows_with_its_work():
    # four times the work, about four times the CPU time (a probe that timed nothing, or a
    # fixed cost, gives about 1)
    small, large = speed_probe_s(200_000), speed_probe_s(800_000)
    assert 2.0 < large / small < 8.0, (small, large)
