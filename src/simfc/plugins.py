"""Third-party extensions found through Python entry points.

A package adds a controller, a network backend or a trajectory by name by declaring an entry
point in one of the groups below (``pyproject.toml``: ``[project.entry-points."simfc.controllers"]
my-ctrl = "my_pkg.module:SPEC"``). The registries read their group the first time a name is
missing, so a fresh pool or Dask worker process finds the same names as the process that
installed nothing but the package. Entries are kept as ``"module:attribute"`` strings and
imported on first use, like the built-in ones.
"""

from __future__ import annotations

from importlib.metadata import entry_points

CONTROLLERS = "simfc.controllers"
NETWORK_BACKENDS = "simfc.network_backends"
TRAJECTORIES = "simfc.trajectories"


def load_entry_points(group: str) -> dict[str, str]:
    """The entry points of ``group`` as ``{name: "module:attribute"}``."""
    return {ep.name: ep.value for ep in entry_points(group=group)}


BUILTIN_TRAJECTORIES = ("line", "circle", "waypoints", "track")

# trajectory kinds registered in this process (``simfc.trajectory.register``); the schema
# checks ``trajectory.kind`` against these, the built-ins and the entry points
registered_trajectories: set[str] = set()


def trajectory_kinds() -> list[str]:
    """Every trajectory kind a scenario may name, sorted."""
    extra = registered_trajectories | set(load_entry_points(TRAJECTORIES))
    return sorted(set(BUILTIN_TRAJECTORIES) | extra)
