"""PingAll on its own: who pings whom, and the loss bookkeeping against a plain reference."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from simfc.pingall import PingAll
from simfc.scenario import PingAllSection


def rounds(app: PingAll, count: int, interval: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (src, dst) of ``count`` rounds, one control time per round (every phase < interval)."""
    return [app.requests(app.section.start_s + (k + 1) * interval) for k in range(count)]


def test_round_robin_pings_every_pair_once_in_n_minus_1_rounds() -> None:
    n = 7
    sec = PingAllSection(start_s=0.0)
    app = PingAll.start(sec, n, np.random.default_rng(1))
    seen = []
    for src, dst in rounds(app, n - 1, sec.interval_s):
        # one ping per UAV per round, never to itself, and every UAV is pinged exactly once
        assert sorted(src.tolist()) == list(range(n))
        assert np.all(src != dst)
        assert sorted(dst.tolist()) == list(range(n))
        seen += list(zip(src.tolist(), dst.tolist(), strict=True))
    assert sorted(seen) == sorted((i, j) for i in range(n) for j in range(n) if i != j)
    # the next round starts the cycle over
    src, dst = app.requests(sec.start_s + n * sec.interval_s)
    assert np.array_equal((dst - src) % n, np.ones(n, dtype=np.int64))


def test_round_robin_in_a_batch_stays_inside_each_run() -> None:
    sec = PingAllSection(start_s=0.0)
    sizes = [4, 1, 5]
    rngs = [np.random.default_rng(s) for s in (1, 2, 3)]
    batch = PingAll.start_many(sec, sizes, rngs)
    alone = [
        PingAll.start(sec, n, np.random.default_rng(s))
        for n, s in zip(sizes, (1, 2, 3), strict=False)
    ]
    off = [0, 4, 5]
    for k in range(6):
        t = (k + 1) * sec.interval_s
        src, dst = batch.requests(t)
        want = [
            (a + o, b + o)
            for app, o in zip(alone, off, strict=False)
            for a, b in zip(*app.requests(t), strict=False)
        ]
        assert sorted(zip(src.tolist(), dst.tolist(), strict=False)) == sorted(want)
        run_of = np.searchsorted(np.array([4, 5, 10]), np.concatenate([src, dst]), side="right")
        assert np.array_equal(run_of[: len(src)], run_of[len(src) :])
    assert 4 not in src  # a run of one UAV has nobody to ping


def test_all_pairs_pings_every_peer_every_round_or_k_sampled_peers() -> None:
    n = 6
    every = PingAll.start(
        PingAllSection(start_s=0.0, pattern="all-pairs"), n, np.random.default_rng(1)
    )
    src, dst = every.requests(1.0)
    assert len(src) == n * (n - 1) and len(
        set(zip(src.tolist(), dst.tolist(), strict=False))
    ) == n * (n - 1)
    some = PingAll.start(
        PingAllSection(start_s=0.0, pattern="all-pairs", peers=2), n, np.random.default_rng(1)
    )
    src, dst = some.requests(1.0)
    assert np.array_equal(np.bincount(src, minlength=n), np.full(n, 2))
    assert np.all(src != dst)
    assert np.array_equal(some.requests(2.0)[1], dst)  # the same sample every round


def test_peers_needs_all_pairs() -> None:
    with pytest.raises(ValidationError, match="all-pairs"):
        PingAllSection(peers=3)


def reference(events, n, timeout, end):  # type: ignore[no-untyped-def]
    """The bookkeeping done the plain way: a dict of pending requests."""
    pending: dict[int, tuple[float, int]] = {}
    sent = np.zeros(n, dtype=np.int64)
    ok = np.zeros(n, dtype=np.int64)
    rtts = []
    for kind, a, b, t in events:
        if kind == "sent":
            for i, s in zip(a.tolist(), b.tolist(), strict=False):
                pending[i] = (t, s)
                sent[s] += 1
        else:
            for r, ta in zip(a.tolist(), b.tolist(), strict=False):
                entry = pending.pop(r, None)
                if entry is not None and ta - entry[0] <= timeout:
                    ok[entry[1]] += 1
                    rtts.append(ta - entry[0])
    late = sum(1 for t0, _ in pending.values() if t0 > end - timeout)
    judged = int(sent.sum()) - late
    return judged - int(ok.sum()), judged, int(ok.sum()), float(np.mean(rtts))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_loss_bookkeeping_matches_a_plain_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, timeout, end = 9, 1.0, 30.0
    sec = PingAllSection(start_s=0.0, timeout_s=timeout)
    app = PingAll.start(sec, n, rng)
    events = []
    next_id = 1
    outstanding: list[tuple[int, float]] = []
    for step in range(1, 301):
        t = step * 0.1
        src, _ = app.requests(t)
        ids = np.arange(next_id, next_id + len(src), dtype=np.int64)
        next_id += len(src)
        if len(ids):
            app.sent_requests(ids, src, t)
            events.append(("sent", ids, src, t))
            outstanding += [(int(i), t) for i in ids]
        # replies: some in time, some late, some twice, some never, some for unknown ids
        back = [(i, t0) for i, t0 in outstanding if rng.random() < 0.4]
        outstanding = [o for o in outstanding if o not in back]
        rid = [i for i, _ in back if rng.random() < 0.85] + [10**9 + step]
        ta = [t + rng.uniform(0.0, 0.15) for _ in rid]
        if rid and rng.random() < 0.3:
            rid.append(rid[0])
            ta.append(ta[0] + 0.05)
        rid_a, ta_a = np.asarray(rid, dtype=np.int64), np.asarray(ta)
        app.replies_arrived(rid_a, ta_a)
        events.append(("reply", rid_a, ta_a, t))
    got = app.summary(end)
    lost, judged, ok, rtt = reference(events, n, timeout, end)
    assert (got["NLP"], got["pings_sent"], got["pings_ok"]) == (lost, judged, ok)
    assert 0 < lost < judged
    assert got["ping_rtt_mean_s"] == pytest.approx(rtt, rel=1e-12)
