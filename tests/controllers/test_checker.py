"""The public controller checker: every built-in controller passes, and each broken
controller is caught by the invariant it breaks."""

from __future__ import annotations

import numpy as np
import pytest

from simfc import controllers
from simfc.controllers import ControllerSpec
from simfc.controllers.base import FlockingParams, Observation


@pytest.mark.parametrize("name", controllers.names())
def test_every_built_in_controller_passes(name: str) -> None:
    controllers.check_controller(name)


def _simfc(obs: Observation, params: FlockingParams) -> np.ndarray:
    return controllers.get("simfc")(obs, params)


def _no_hold(obs: Observation, p: FlockingParams) -> np.ndarray:
    return _simfc(obs, p) + np.array([0.1, 0.0, 0.0])


def _climbs(obs: Observation, p: FlockingParams) -> np.ndarray:
    out = _simfc(obs, p)
    out[obs.has_leader, 2] = 1.0
    return out


def _too_fast(obs: Observation, p: FlockingParams) -> np.ndarray:
    out = _simfc(obs, p)
    out[obs.has_leader, 0] = 2.0 * p.v_max
    return out


def _mutates(obs: Observation, p: FlockingParams) -> np.ndarray:
    obs.pos[:, 0] += 1.0
    return _simfc(obs, p)


def _random(obs: Observation, p: FlockingParams) -> np.ndarray:
    out = _simfc(obs, p)
    out[obs.has_leader, 0] += np.random.default_rng().uniform(0, 1e-3, int(obs.has_leader.sum()))
    return out


def _uses_other_rows(obs: Observation, p: FlockingParams) -> np.ndarray:
    out = _simfc(obs, p)
    out[obs.has_leader, 1] += 1e-3 * obs.n
    return out


@pytest.mark.parametrize(
    ("control", "message"),
    [
        (_no_hold, "no hold"),
        (_climbs, "not horizontal"),
        (_too_fast, "faster than v_max"),
        (_mutates, "changed its input"),
        (_random, "not deterministic"),
        (_uses_other_rows, "alone differs"),
    ],
)
def test_a_broken_controller_is_caught(control: object, message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        controllers.check_controller(ControllerSpec(control=control))  # type: ignore[arg-type]


def test_a_bad_neighbor_radius_is_caught() -> None:
    spec = ControllerSpec(control=_simfc, neighbor_radius=lambda p: 0.0)
    with pytest.raises(AssertionError, match="neighbour radius"):
        controllers.check_controller(spec)
