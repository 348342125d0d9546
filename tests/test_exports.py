"""The public names: ``simfc.__all__`` is sorted and every name in it exists."""

from __future__ import annotations

import simfc


def test_all_is_sorted_and_unique() -> None:
    assert simfc.__all__ == sorted(simfc.__all__)
    assert len(set(simfc.__all__)) == len(simfc.__all__)


def test_every_exported_name_exists() -> None:
    missing = [name for name in simfc.__all__ if not hasattr(simfc, name)]
    assert missing == []


def test_star_import_gives_exactly_all() -> None:
    namespace: dict[str, object] = {}
    exec("from simfc import *", namespace)
    assert sorted(k for k in namespace if k != "__builtins__") == sorted(simfc.__all__)


def test_public_classes_and_functions_are_exported() -> None:
    public = {
        name
        for name, value in vars(simfc).items()
        if not name.startswith("_") and getattr(value, "__module__", "").startswith("simfc")
    }
    assert public <= set(simfc.__all__)
