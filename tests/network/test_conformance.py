"""Every backend meets the generic invariants of :func:`conformance.check_backend`."""

from __future__ import annotations

import pytest

from simfc.network import check_backend


@pytest.mark.parametrize("name", ["ideal", "channel"])
def test_backend_conformance(name: str) -> None:
    summary = check_backend(name)
    # something of every kind got through (the line scenario's links are short)
    for kind in ("STATUS", "BEACON", "LOCATION", "PING_REQUEST"):
        assert summary["delivered"].get(kind, 0) > 0.5 * summary["offered"][kind], kind


def test_ideal_delivers_everything() -> None:
    summary = check_backend("ideal")
    assert summary["delivered"] == summary["offered"]


def test_channel_conformance_with_lossy_settings() -> None:
    # short range, no retries, tiny queues: the invariants hold when much is lost too
    summary = check_backend(
        "channel",
        [
            "network.channel.retry_limit=0",
            "network.channel.queue_packets=1",
            "network.channel.sinr_50_db=40.0",
            "swarm.follower_radius_m=60.0",
        ],
    )
    total = sum(summary["delivered"].values())
    assert 0 < total < sum(summary["offered"].values())
