"""Wind: the mean wind's direction and the Ornstein-Uhlenbeck gusts' statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simfc import environment
from simfc.rng import stream
from simfc.scenario import WindSection


@pytest.mark.parametrize(
    ("deg", "want"),
    [(0.0, (3.0, 0.0)), (90.0, (0.0, 3.0)), (225.0, (-2.1213203435596424, -2.1213203435596424))],
)
def test_mean_wind_blows_toward_its_direction(deg: float, want: tuple[float, float]) -> None:
    w = environment.mean_wind(WindSection(mean_mps=3.0, direction_deg=deg))
    np.testing.assert_allclose(w, want, atol=1e-12)


def test_gusts_are_stationary_with_the_right_sigma_and_correlation() -> None:
    sec = WindSection(gust_sigma_mps=0.5, gust_tau_s=2.0)
    rng = np.random.default_rng(11)
    n, dt = 40_000, 0.1
    g0 = environment.initial_gusts(sec, n, rng)
    g = g0
    for _ in range(20):  # 2 s, one correlation time
        g = environment.step_gusts(sec, g, dt, rng)
    # stationary: the standard deviation per axis stays sigma (4 % is ~6 standard errors)
    assert abs(float(g0.std()) - 0.5) < 0.02
    assert abs(float(g.std()) - 0.5) < 0.02
    # correlation over t is exp(-t / tau)
    corr = float(np.mean(g0 * g) / (0.5 * 0.5))
    assert abs(corr - math.exp(-2.0 / 2.0)) < 0.02
    assert abs(float(g.mean())) < 0.01


def test_no_gust_sigma_means_no_gusts() -> None:
    sec = WindSection(gust_sigma_mps=0.0)
    rng = np.random.default_rng(0)
    g = environment.initial_gusts(sec, 5, rng)
    assert np.all(g == 0.0)
    assert environment.step_gusts(sec, g, 0.1, rng) is g


def test_gusts_are_reproducible_from_the_seed() -> None:
    sec = WindSection()
    a = environment.step_gusts(
        sec, environment.initial_gusts(sec, 4, stream(3, "wind")), 0.1, stream(3, "wind")
    )
    b = environment.step_gusts(
        sec, environment.initial_gusts(sec, 4, stream(3, "wind")), 0.1, stream(3, "wind")
    )
    c = environment.initial_gusts(sec, 4, stream(4, "wind"))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(environment.initial_gusts(sec, 4, stream(3, "wind")), c)


def test_random_streams_are_independent_per_subsystem() -> None:
    a = stream(1, "wind").random(8)
    b = stream(1, "init").random(8)
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(a, stream(1, "wind").random(8))


@pytest.mark.parametrize("rho", [0.5, 0.9])
def test_correlated_gusts_keep_sigma_and_tau_and_have_correlation_rho(rho: float) -> None:
    """Over many runs of a 2-UAV swarm: each gust an OU of sigma, tau; across UAVs corr rho."""
    sec = WindSection(gust_sigma_mps=0.5, gust_tau_s=2.0, gust_correlation=rho)
    rng = np.random.default_rng(5)
    runs, dt = 8_000, 0.1
    g0 = np.stack([environment.initial_gusts(sec, 2, rng) for _ in range(runs)])  # (runs, 2, 2)
    g = g0
    for _ in range(20):
        g = np.stack([environment.step_gusts(sec, x, dt, rng) for x in g])
    for x in (g0, g):
        assert abs(float(x.std()) - 0.5) < 0.02
        across = float(np.mean(x[:, 0] * x[:, 1]) / 0.25)
        assert abs(across - rho) < 0.04
    over_t = float(np.mean(g0 * g) / 0.25)
    assert abs(over_t - math.exp(-1.0)) < 0.04


def test_zero_correlation_draws_what_it_always_drew() -> None:
    sec = WindSection(gust_correlation=0.0)
    rng, ref = np.random.default_rng(2), np.random.default_rng(2)
    g = environment.initial_gusts(sec, 3, rng)
    np.testing.assert_array_equal(g, 0.5 * ref.standard_normal((3, 2)))
    a = math.exp(-0.1 / 2.0)
    np.testing.assert_array_equal(
        environment.step_gusts(sec, g, 0.1, rng),
        a * g + 0.5 * math.sqrt(1 - a * a) * ref.standard_normal((3, 2)),
    )


@pytest.mark.parametrize("same", [True, False, "correlated"])
def test_a_batch_of_gusts_steps_as_each_run_alone(same: bool | str) -> None:
    """GustSteps (the batched loop's gusts, drawn ahead in blocks) is step_gusts of each run
    with its own generator, bit for bit (one wind for all runs, or each run its own, a calm one
    and a correlated one among them), past the end of a block."""
    if same == "correlated":
        secs = [WindSection(gust_sigma_mps=0.5, gust_tau_s=2.0, gust_correlation=0.6)] * 3
    elif same:
        secs = [WindSection(gust_sigma_mps=0.5, gust_tau_s=2.0)] * 3
    else:
        secs = [
            WindSection(gust_sigma_mps=0.5, gust_tau_s=2.0),
            WindSection(gust_sigma_mps=0.0),
            WindSection(gust_sigma_mps=1.5, gust_tau_s=0.7, gust_correlation=0.3),
        ]
    sizes = [4, 2, 5]
    alone = [np.random.default_rng(s) for s in range(3)]
    batch = [np.random.default_rng(s) for s in range(3)]
    g = [environment.initial_gusts(sec, n, r) for sec, n, r in zip(secs, sizes, alone, strict=True)]
    for sec, n, r in zip(secs, sizes, batch, strict=True):
        environment.initial_gusts(sec, n, r)  # the same draws, to keep the streams in step
    gb = np.concatenate(g)
    steps = environment.GustSteps(secs, sizes, 0.1, batch)
    assert steps.normals.block == 64
    for _ in range(70):
        g = [
            environment.step_gusts(sec, x, 0.1, r) for sec, x, r in zip(secs, g, alone, strict=True)
        ]
        gb = steps.step(gb)
        np.testing.assert_array_equal(gb, np.concatenate(g))
    if same is False:
        assert np.all(gb[4:6] == 0.0)  # the calm run
