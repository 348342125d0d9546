"""The field runtime (paper Sec. V-B): one SIMFC agent per UAV, UDP between them, MAVLink to
each autopilot.

- :mod:`~simfc.field.core`: one UAV's share of the simulator's control period (knowledge,
  controller, Algorithm 2), no I/O;
- :mod:`~simfc.field.agent`: ``simfc agent``, the asyncio runtime around it;
- :mod:`~simfc.field.wire`: the signed, versioned datagram format (``docs/wire-format.md``);
- :mod:`~simfc.field.radio`: UDP multicast or a unicast peer list, and the RSS sources;
- :mod:`~simfc.field.vehicle`: the MAVLink link to an ArduPilot Copter (pymavlink);
- :mod:`~simfc.field.vehicle_sim`: ``simfc vehicle-sim``, a MAVLink Copter on simfc's dynamics;
- :mod:`~simfc.field.frames`: geodetic fixes to the swarm's common east-north-up frame;
- :mod:`~simfc.field.flightlog`: agent logs, the merged ``flight.parquet``, its metrics;
- :mod:`~simfc.field.swarm_up`: ``simfc swarm up|down``;
- :mod:`~simfc.field.cli`: the commands (``add_field_commands``).

pymavlink is an optional dependency (``pip install 'simfc[field]'``), imported on first use.
See ``docs/field.md``.
"""
