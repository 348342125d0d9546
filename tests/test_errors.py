"""``InputError`` crosses process boundaries intact (pool and Dask workers pickle it)."""

from __future__ import annotations

import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from simfc import scenario as sc
from simfc.errors import InputError


def _load_bad() -> None:
    sc.load("line", ["flocking.r1_m=80"])  # r1 above r2: refused


def test_input_error_pickles_with_its_field_and_reason() -> None:
    e = pickle.loads(pickle.dumps(InputError("swarm.size", "too many UAVs")))
    assert isinstance(e, InputError)
    assert (e.field, e.reason, str(e)) == (
        "swarm.size",
        "too many UAVs",
        "swarm.size: too many UAVs",
    )


def test_an_input_error_in_a_worker_process_reaches_the_caller() -> None:
    with ProcessPoolExecutor(1) as pool, pytest.raises(InputError) as err:
        pool.submit(_load_bad).result(timeout=120)
    assert err.value.field.startswith("flocking")
