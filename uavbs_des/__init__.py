"""uavbs-des: a discrete-event simulator of UAV aerial base stations.

The package is layered, imports flowing one way only:

1. models (:mod:`uavbs_des.models`, pure numpy): physics, devices, learning, baselines' searches,
   metrics, random streams and the scenario (:mod:`~uavbs_des.models.config`);
2. SimPy actors (the top-level :mod:`actors` package), built on those models;
3. the front (the other modules of this package): :mod:`run`, :mod:`results`, :mod:`cli`.

Importing :mod:`uavbs_des` itself loads nothing but the version, so the actors can import the
models without pulling in the front.
"""

__version__ = "0.1.0"
