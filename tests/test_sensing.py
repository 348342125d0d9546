"""Sensing (Sec. IV-A): RSS ranging eq. (11), threat set eq. (12), EWMA eq. (13), GNSS, fusion."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from simfc import sensing
from simfc.network.propagation import BAND_2G4, BAND_5G, distance_m, rss_dbm
from simfc.scenario import GnssSection, RssSection, SensingSection


@pytest.mark.parametrize("band", [BAND_2G4, BAND_5G])
@pytest.mark.parametrize("q", [1.6, 2.0, 3.1])
def test_eq12_threshold_inverted_by_eq11_is_exactly_r1(band: int, q: float) -> None:
    rss = RssSection(q=q, shadowing_sigma_db=0.0)
    r1 = 2.0
    rss_max = sensing.rss_max_dbm(rss, np.array([band]), r1)
    d = sensing.rss_range_m(rss, rss_max, np.array([band]))
    assert d[0] == pytest.approx(r1, rel=1e-12)


@given(st.floats(1.0, 2000.0), st.floats(-40.0, -10.0), st.floats(1.5, 4.0))
def test_eq11_inverts_the_path_loss(d: float, A: float, q: float) -> None:
    r = rss_dbm(np.array([d]), A, q)
    assert distance_m(r, A, q)[0] == pytest.approx(d, rel=1e-9)
    # independent form of eq. (11) with w = 0
    assert 10 ** ((A - r[0]) / (10 * q)) == pytest.approx(d, rel=1e-9)


def test_ewma_matches_eq13() -> None:
    a = 0.3
    samples = np.array([-50.0, -52.0, -47.0, -60.0, -55.0])
    e = np.array([np.nan])
    manual = None
    for s in samples:
        e = sensing.ewma(e, np.array([s]), a)
        manual = s if manual is None else (1 - a) * manual + a * s
        assert e[0] == pytest.approx(manual)


def test_update_rss_applies_several_samples_of_one_pair_in_time_order() -> None:
    kn = sensing.Knowledge.empty(4)
    a = 0.5
    dst = np.array([1, 1, 1, 2])
    src = np.array([0, 0, 0, 3])
    t = np.array([0.3, 0.1, 0.2, 0.1])  # out of order on purpose
    rss = np.array([-70.0, -50.0, -60.0, -40.0])
    band = np.full(4, BAND_5G)
    kn = sensing.update_rss(kn, dst, src, rss, t, band, a)
    e, stamp = sensing.lookup_erss(kn, np.array([1, 2, 0]), np.array([0, 3, 1]))
    # time order: -50, -60, -70 -> ((-50)*.5 + -60*.5)*.5 + -70*.5 = -62.5
    assert e[0] == pytest.approx(-62.5)
    assert stamp[0] == pytest.approx(0.3)
    assert e[1] == pytest.approx(-40.0)
    assert np.isnan(e[2])  # (0, 1) never heard: directed pairs
    assert np.all(np.diff(kn.key) > 0)


def test_neighbor_reports_keep_the_newest() -> None:
    kn = sensing.Knowledge.empty(3)
    p_old, p_new = np.array([[1.0, 0, 0]]), np.array([[5.0, 0, 0]])
    z = np.zeros((1, 3))
    band = np.array([BAND_5G])
    kn = sensing.update_neighbors(kn, np.array([0]), np.array([1]), p_new, z, np.array([2.0]), band)
    kn = sensing.update_neighbors(kn, np.array([0]), np.array([1]), p_old, z, np.array([1.0]), band)
    assert kn.nb_pos[0, 0] == 5.0 and kn.nb_stamp[0] == 2.0


def test_gnss_error_statistics() -> None:
    g = GnssSection(bias_sigma_m=1.5, bias_tau_s=60.0, noise_sigma_m=0.5, update_s=0.2)
    rng = np.random.default_rng(0)
    pos = np.zeros((4000, 3))
    pos[:, 2] = 100.0
    rec = sensing.Gnss.start(g, pos, rng)
    err = rec.fix[:, :2] - pos[:, :2]
    # per-axis error: bias and white noise add in variance
    assert err.std() == pytest.approx(np.hypot(1.5, 0.5), rel=0.05)
    assert np.all(rec.fix[:, 2] == 100.0)
    # the bias is slowly varying: a fix one update later has nearly the same bias
    later = rec.step(g, 0.2, pos, rng)
    assert np.corrcoef(rec.bias[:, 0], later.bias[:, 0])[0, 1] > 0.99
    assert later.step(g, 0.25, pos, rng) is later  # no fix before update_s has passed


def test_fusion_uses_rss_close_by_and_gnss_beyond() -> None:
    s = SensingSection(rss=RssSection(shadowing_sigma_db=0.0))
    A = s.rss.A_5g_dbm
    true = np.array([10.0, 100.0])
    erss = rss_dbm(true, A, s.rss.q)
    gnss_d = true + np.array([3.0, 3.0])  # GNSS error of 3 m
    band = np.full(2, BAND_5G)
    d = sensing.fused_distance(s, 70.0, gnss_d, erss, np.zeros(2), band, t=0.0)
    assert d[0] == pytest.approx(10.0)  # RSS ranging below r2
    assert d[1] == pytest.approx(103.0)  # GNSS beyond r2
    # stale RSS falls back to GNSS
    d = sensing.fused_distance(s, 70.0, gnss_d, erss, np.full(2, -100.0), band, t=0.0)
    assert d[0] == pytest.approx(13.0)


def test_threat_set_by_rss_in_the_observation() -> None:
    """Eq. (12): j is a threat of i exactly when ERSS_ij >= RSS_max (the RSS at r1)."""
    s = SensingSection(rss=RssSection(shadowing_sigma_db=0.0))
    n = 3
    kn = sensing.Knowledge.empty(n)
    pos = np.array([[0.0, 0, 90], [1.5, 0, 90], [3.0, 0, 90]])
    band = np.full(2, BAND_5G)
    d = np.array([1.5, 3.0])
    kn = sensing.update_neighbors(
        kn, np.array([0, 0]), np.array([1, 2]), pos[1:], np.zeros((2, 3)), np.zeros(2), band
    )
    kn = sensing.update_rss(
        kn,
        np.array([0, 0]),
        np.array([1, 2]),
        rss_dbm(d, s.rss.A_5g_dbm, s.rss.q),
        np.zeros(2),
        band,
        1.0,
    )
    mask = np.ones(len(kn.key), dtype=bool)
    obs, j, _ = sensing.realistic_observation(
        kn, s, 2.0, 70.0, 0.0, pos, np.zeros((n, 3)), np.array([False, True, True]), mask, 3.0
    )
    threat = dict(zip(j.tolist(), obs.pair_threat.tolist(), strict=True))
    assert threat == {1: True, 2: False}
    dist = np.linalg.norm(obs.pair_offset, axis=1)
    assert np.allclose(np.sort(dist), d)


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("sensing.rss.q=-2", "sensing.rss.q"),
        ("timing.T21_s=9", "timing"),
        ("network.backend=carrier-pigeon", "network.backend"),
        ("sensing.rss.ewma_weight=0", "sensing.rss.ewma_weight"),
    ],
)
def test_bad_sensing_and_network_input_is_one_line(
    override: str, field: str, tmp_path, simfc_cli
) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "o"
    p = simfc_cli("run", "line", "--set", override, "--out", str(out))
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in p.stderr
    assert not out.exists()
