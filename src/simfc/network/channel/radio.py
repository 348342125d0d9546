"""Attempts of the ``channel`` backend: success draws, shadowing, hidden-terminal interference,
retries.

A frame's attempt reaches a receiver with ``RSS = mean + w`` (``w`` the shadowing, drawn per
reception and attempt), ``SINR = RSS - 10 log10(N + I)`` (``I`` the mean powers of the hidden
terminals that overlap it, each with probability ``1 - exp(-lambda (T_frame + T_other))``) and
packet error rate :func:`~simfc.network.channel.phy.per_logistic`. A frame that met a same-slot
contender is lost (*collision*); a loss is also a collision when the draw would have passed
without the interference, else a *per_error*. A unicast hop is retried up to ``retry_limit``
times with a doubled contention window.

Draws, per run (as alone), each kind from its own stream (:class:`Streams`): the frames'
backoffs and same-slot draws, the shadowing, the overlap draws, the error draws of each attempt;
then per retry those of the retried frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from simfc.network.base import FloatArray, IntArray
from simfc.network.channel.mac import XYZ, Contention, d2_of
from simfc.network.channel.phy import BoolArray, Phy, per_logistic
from simfc.network.channel.replicas import Layout, Streams
from simfc.network.channel.tables import COLLISION, PER_ERROR, any_, where_
from simfc.network.routing import expand
from simfc.scenario import ChannelSection

Rx = tuple[IntArray, IntArray, IntArray, FloatArray]  # frame, receiver, reception row, mean RSS


class Outcome(NamedTuple):
    """Every attempt of every frame of a hop level."""

    attempts: FloatArray  # (frames,) attempts made
    backoff: FloatArray  # (frames,) backoff time of all attempts (s)
    ok: BoolArray  # (receptions,) received
    rss: FloatArray  # (receptions,) RSS of the last attempt (dBm)
    cause: IntArray  # (receptions,) cause of the last failure
    fails: IntArray | None  # (R, 2) failed attempts by run: per_error, collision (None: 0)


@dataclass(frozen=True)
class Radio:
    """What the attempts need: constants, the runs' layout and generators."""

    phy: Phy
    sec: ChannelSection
    layout: Layout
    streams: Streams

    def transmit(
        self,
        xyz: XYZ,
        rep_f: IntArray,
        q: IntArray,
        C: Contention,
        rx: Rx,
        air: FloatArray,
        sync: tuple[IntArray, IntArray] | None = None,
        p_first: FloatArray | None = None,
    ) -> Outcome:
        """Every attempt of the frames (sorted by run; ``rep_f`` their runs, ``q`` their rows
        in ``C``) at their receptions ``rx``; ``sync``: the pairs ``(f, g)`` of frames that
        start together (:func:`~simfc.network.channel.mac.synchronous_starts`), whose first
        attempts overlap for certain; ``p_first``: per frame, the probability that its first
        attempt meets a same-slot contender where the period's timeline gives one
        (:func:`~simfc.network.channel.mac.deferral_collisions`; NaN: the mean field's)."""
        phy, sec, lay = self.phy, self.sec, self.layout
        rx_f, _, rx_r, _ = rx
        nf = len(rep_f)
        fails: list[IntArray] = []
        attempts = np.ones(nf)
        act = np.arange(nf)
        c_f = lay.counts(rep_f)
        c_rx = lay.counts(rep_f, rx_f)
        cand = self._candidates(C, q, act)
        c_h = lay.counts(rep_f, cand[0]) if cand is not None else [0] * lay.R
        bo, *draws = self.streams.attempt(c_f, c_rx, c_h, sec.cw_min + 1)
        backoff = bo * phy.slot
        if sync is not None and not len(sync[0]):
            sync = None
        ok, rss, cause = self._attempt(
            xyz, rep_f, q, C, rx, air, act, None, cand, draws, fails, sync, p_first
        )
        pend = where_((rx_r < 0) & ~ok)  # unicast hops (one reception each) to retry
        for k in range(1, sec.retry_limit + 1):
            if not len(pend):
                break
            act = rx_f[pend]
            attempts[act] += 1.0
            cw = min((sec.cw_min + 1) * 2**k - 1, sec.cw_max)
            c_a = lay.counts(rep_f, act)
            cand = self._candidates(C, q, act)
            c_h = lay.counts(rep_f, act[cand[0]]) if cand is not None else [0] * lay.R
            bo, *draws = self.streams.attempt(c_a, c_a, c_h, cw + 1)
            backoff[act] += bo * phy.slot
            good, s, why = self._attempt(xyz, rep_f, q, C, rx, air, act, pend, cand, draws, fails)
            ok[pend], rss[pend], cause[pend] = good, s, why
            pend = pend[~good]
        n_fail = (fails[0] if len(fails) == 1 else sum(fails[1:], fails[0])) if fails else None
        return Outcome(attempts, backoff, ok, rss, cause, n_fail)

    @staticmethod
    def _candidates(C: Contention, q: IntArray, act: IntArray) -> tuple[IntArray, IntArray] | None:
        """The hidden terminals that may overlap frames ``act``: (index into ``act``,
        interferer row of ``C``); None when there are none."""
        if not len(C.h_idx):
            return None
        qa = q[act]
        lo = C.h_ptr[qa]
        pf, ph = expand(lo, C.h_ptr[qa + 1] - lo)
        if not len(pf):
            return None
        return pf, C.h_idx[ph]

    def _attempt(
        self,
        xyz: XYZ,
        rep_f: IntArray,
        q: IntArray,
        C: Contention,
        rx: Rx,
        air: FloatArray,
        act: IntArray,
        rxs: IntArray | None,
        cand: tuple[IntArray, IntArray] | None,
        draws: list[FloatArray],
        fails: list[IntArray],
        sync: tuple[IntArray, IntArray] | None = None,
        p_first: FloatArray | None = None,
    ) -> tuple[BoolArray, FloatArray, IntArray]:
        """One attempt of frames ``act`` at receptions ``rxs``, one per frame, aligned (None:
        every frame, at all its receptions); ``sync`` (first attempts only, ``rxs`` None):
        frame pairs that overlap for certain."""
        phy, sec = self.phy, self.sec
        u_slot, z, u_overlap, u_err = draws
        rx_f, _, _, mean = rx
        every = rxs is None
        p_slot = C.p_slot[q if every else q[act]]
        if p_first is not None:  # first attempts: the timeline's, where it has one
            p_slot = np.where(np.isnan(p_first), p_slot, p_first)
        slot_hit = u_slot < p_slot
        any_hit = any_(slot_hit)
        hit = slot_hit[rx_f] if every and any_hit else slot_hit
        S = (mean if every else mean[rxs]) + phy.sigma_db * z
        sync_mw, deaf = self._synchronous(xyz, q, C, rx, len(air), sync) if sync else (None, None)
        if deaf is not None and any_(deaf):  # every reception (first attempts)
            hit = hit | deaf if any_hit else deaf
            any_hit = True
        interference = self._interference(xyz, C, air, act, rxs, rx, cand, u_overlap, q, sync)
        if sync_mw is not None:
            interference = sync_mw if interference is None else interference + sync_mw
        if interference is None:
            sinr = S - phy.noise_dbm
        else:
            sinr = S - 10.0 * np.log10(phy.noise_mw + interference)
        fail = u_err < per_logistic(sinr, sec.sinr_50_db, sec.sinr_slope_db)
        if any_hit:
            fail |= hit
        cause = np.zeros(len(S), dtype=np.int64)
        bad = where_(fail)
        if len(bad):
            alone = per_logistic(S[bad] - phy.noise_dbm, sec.sinr_50_db, sec.sinr_slope_db)
            per_err = u_err[bad] < alone
            if any_hit:
                per_err &= ~hit[bad]
            cause[bad] = np.where(per_err, PER_ERROR, COLLISION)
            R = self.layout.R
            if R == 1:
                n_per = int(per_err.sum())
                fails.append(np.array([[n_per, len(bad) - n_per]]))
            else:
                r = rep_f[rx_f[bad] if every else rx_f[rxs][bad]] * 2
                fails.append(
                    np.bincount(np.where(per_err, r, r + 1), minlength=2 * R).reshape(R, 2)
                )
        return ~fail, S, cause

    def _interference(
        self,
        xyz: XYZ,
        C: Contention,
        air: FloatArray,
        act: IntArray,
        rxs: IntArray | None,
        rx: Rx,
        cand: tuple[IntArray, IntArray] | None,
        u_overlap: FloatArray,
        q: IntArray | None = None,
        sync: tuple[IntArray, IntArray] | None = None,
    ) -> FloatArray | None:
        """Interference (mW) at each reception of ``rxs`` (None: all) from the hidden terminals
        that overlap its frame in this attempt (a synchronous partner, ``sync``, counted apart);
        None when none does."""
        if cand is None:
            return None
        pf, g = cand
        f = act[pf]
        overlap = u_overlap < 1.0 - np.exp(-C.lam[g] * (air[f] + C.tau[g]))
        if sync is not None and q is not None:
            nq = len(C.key)
            overlap &= ~np.isin(f * nq + g, sync[0] * nq + q[sync[1]])
        if not any_(overlap):
            return None
        g, pf = g[overlap], pf[overlap]
        rx_f, rx_n = rx[0], rx[1]
        if rxs is None:  # every reception of the frame
            ptr = rx_f.searchsorted(np.arange(len(air) + 1))
            f = act[pf]
            k, at = expand(ptr[f], ptr[f + 1] - ptr[f])
            g = g[k]
            n_rx = rx_n[at]
            m = len(rx_f)
        else:
            at = pf
            n_rx = rx_n[rxs[at]]
            m = len(rxs)
        d2 = d2_of(xyz, C.node[g], n_rx)
        mw = 10.0 ** (self.phy.mean_rss(d2, C.band[g]) / 10.0)
        total: FloatArray = np.bincount(at, weights=mw, minlength=m).astype(np.float64, copy=False)
        return total

    def _synchronous(
        self,
        xyz: XYZ,
        q: IntArray,
        C: Contention,
        rx: Rx,
        nf: int,
        sync: tuple[IntArray, IntArray],
    ) -> tuple[FloatArray, BoolArray]:
        """At every reception: the power (mW) of the frames that start with its frame, and
        whether its receiver is one of their transmitters (deaf while it sends)."""
        rx_f, rx_n = rx[0], rx[1]
        sf, sg = sync
        ptr = rx_f.searchsorted(np.arange(nf + 1))
        k, at = expand(ptr[sf], ptr[sf + 1] - ptr[sf])
        g = q[sg[k]]
        n_rx = rx_n[at]
        mw = 10.0 ** (self.phy.mean_rss(d2_of(xyz, C.node[g], n_rx), C.band[g]) / 10.0)
        own = C.node[g] == n_rx
        m = len(rx_f)
        total = np.bincount(at, weights=np.where(own, 0.0, mw), minlength=m)
        deaf = np.zeros(m, dtype=bool)
        deaf[at[own]] = True
        return total.astype(np.float64, copy=False), deaf
