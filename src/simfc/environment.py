"""Wind: a mean wind plus an Ornstein-Uhlenbeck gust per UAV ("random wind interference", V-A).

The horizontal wind at UAV i is ``w_i(t) = w_mean + g_i(t)``. ``w_mean`` has speed ``mean_mps``
and blows *toward* ``direction_deg`` (counter-clockwise from east, like every heading in simfc).
Each gust ``g_i`` is an independent two-dimensional Ornstein-Uhlenbeck process with stationary
standard deviation ``gust_sigma_mps`` per axis and correlation time ``gust_tau_s``, sampled
exactly at the control period:

    g(t + dt) = g(t) e^(-dt/tau) + sigma sqrt(1 - e^(-2 dt/tau)) xi,   xi ~ N(0, I).

It starts in its stationary distribution, so there is no transient.

With ``gust_correlation = rho > 0`` each innovation (and the start) is
``sqrt(rho) xi_c + sqrt(1 - rho) xi_i``, ``xi_c`` one draw for the whole swarm of a run: every
gust stays an OU process of the same sigma and tau, and two UAVs' gusts have correlation rho at
every time (turbulence is correlated over the gust length scale, hundreds of metres at 100 m
altitude, more than a flock's size). ``rho = 0`` draws exactly what it always drew.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from simfc.rng import NormalBlocks
from simfc.scenario import WindSection

FloatArray = NDArray[np.float64]


def mean_wind(section: WindSection) -> FloatArray:
    """The mean wind vector ``(2,)`` (m/s)."""
    a = math.radians(section.direction_deg)
    return section.mean_mps * np.array([math.cos(a), math.sin(a)])


def _innovations(
    section: WindSection, shape: tuple[int, ...], rng: np.random.Generator
) -> FloatArray:
    """Standard normal draws ``shape`` ``(n, 2)``, correlated ``gust_correlation`` across rows."""
    rho = section.gust_correlation
    if rho == 0.0:
        return rng.standard_normal(shape)
    common = rng.standard_normal((1, shape[1]))
    return math.sqrt(rho) * common + math.sqrt(1.0 - rho) * rng.standard_normal(shape)


def initial_gusts(section: WindSection, n: int, rng: np.random.Generator) -> FloatArray:
    """Gusts ``(n, 2)`` drawn from the stationary distribution."""
    return section.gust_sigma_mps * _innovations(section, (n, 2), rng)


def step_gusts(
    section: WindSection, gust: FloatArray, dt: float, rng: np.random.Generator
) -> FloatArray:
    """The gusts ``dt`` later (exact OU transition)."""
    if section.gust_sigma_mps == 0.0:
        return gust
    a = math.exp(-dt / section.gust_tau_s)
    b = section.gust_sigma_mps * math.sqrt(1.0 - a * a)
    return a * gust + b * _innovations(section, gust.shape, rng)


class GustSteps:
    """:func:`step_gusts` for a batch of runs (run ``r``: ``sizes[r]`` rows of the gusts, its own
    section and generator, ``dims`` axes), the innovations drawn ahead in blocks
    (:class:`simfc.rng.NormalBlocks`): each run's gusts are bit for bit those it has alone, and
    a step is a few array operations whatever the number of runs. The generators must be the
    runs' wind streams, past their :func:`initial_gusts` and used by nothing else."""

    def __init__(
        self,
        sections: list[WindSection],
        sizes: list[int],
        dt: float,
        rngs: list[np.random.Generator] | tuple[np.random.Generator, ...],
        dims: int = 2,
    ) -> None:
        n = sum(sizes)
        a = np.ones(n)
        b = np.zeros(n)
        counts = []
        ind = np.zeros((n, dims), dtype=np.int64)  # where each row's own draw sits
        com = np.zeros((n, dims), dtype=np.int64)  # and its run's common draw (rho > 0)
        w_com = np.zeros(n)
        w_ind = np.ones(n)
        start = pos = 0
        for section, m in zip(sections, sizes, strict=True):
            rows = slice(start, start + m)
            start += m
            if section.gust_sigma_mps == 0.0 or m == 0:
                counts.append(0)
                continue
            ar = math.exp(-dt / section.gust_tau_s)
            a[rows] = ar
            b[rows] = section.gust_sigma_mps * math.sqrt(1.0 - ar * ar)
            rho = section.gust_correlation
            if rho != 0.0:
                com[rows] = pos + np.arange(dims)
                w_com[rows] = math.sqrt(rho)
                w_ind[rows] = math.sqrt(1.0 - rho)
                pos += dims
            ind[rows] = pos + np.arange(m * dims).reshape(m, dims)
            pos += m * dims
            counts.append(m * dims + (dims if rho != 0.0 else 0))
        self.still = b == 0.0
        self.calm = bool(self.still.all())
        one = len({(s.gust_sigma_mps, s.gust_tau_s) for s in sections}) == 1
        # one wind for the batch (replicas): scalar a and b, the draws in row order
        self.ab: tuple[float, float] | None = (float(a[0]), float(b[0])) if one else None
        self.plain = not self.still.any() and not np.any(w_com) and one
        self.a, self.b, self.ind, self.com, self.w_com, self.w_ind = a, b, ind, com, w_com, w_ind
        self.normals = NormalBlocks(list(rngs), counts)

    def step(self, gust: FloatArray) -> FloatArray:
        """The gusts one ``dt`` on."""
        if self.calm:
            return gust
        v = self.normals.next()
        if self.plain:
            assert self.ab is not None
            a0, b0 = self.ab
            return a0 * gust + b0 * v.reshape(gust.shape)
        xi = v[self.ind]
        if np.any(self.w_com):
            corr = self.w_com > 0.0
            xi[corr] = (
                self.w_com[corr, None] * v[self.com[corr]] + self.w_ind[corr, None] * xi[corr]
            )
        if self.ab is not None and not self.still.any():
            a0, b0 = self.ab
            return a0 * gust + b0 * xi
        out = self.a[:, None] * gust + self.b[:, None] * xi
        return np.where(self.still[:, None], gust, out)
