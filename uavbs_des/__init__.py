"""uavbs-des: a discrete-event simulator of UAV aerial base stations.

The package is layered, imports flowing one way only:

1. models (this package, pure numpy): :mod:`constants`, :mod:`energy`, :mod:`channel`,
   :mod:`metrics`, :mod:`mobility`, :mod:`placement`, :mod:`qlearning`, :mod:`reward`,
   :mod:`streams`, :mod:`config`;
2. SimPy actors (the top-level :mod:`actors` package), built on those models;
3. the front (this package again): :mod:`run`, :mod:`results`, :mod:`cli`.

Importing :mod:`uavbs_des` itself loads nothing but the version, so the actors can import the
models without pulling in the front.
"""

__version__ = "0.1.0"
