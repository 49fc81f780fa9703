"""coop_drake: adaptive control of redundant multiple robots in cooperative motion.

An implementation, as Drake systems, of M. Zribi, S. Ahmad and S. Luo, "Adaptive
Control of Redundant Multiple Robots in Cooperative Motion" (J. Intelligent and
Robotic Systems, 1996). Equation numbers in docstrings refer to that paper.

Conventions used everywhere in the package (the paper's, not Drake's):

* Twists are ordered linear first, ``[v; w]``; wrenches force first, ``[f; eta]``.
  Drake's ``SpatialVelocity``/``SpatialForce`` are angular first and are reordered
  at the boundary.
* Everything is expressed in the world frame unless a name says otherwise.
* Quaternions are ``(w, x, y, z)``.
* A body's inertial parameters are ``[m, m*cx, m*cy, m*cz, Ixx, Iyy, Izz, Ixy, Ixz,
  Iyz]``: mass, first moment and rotational inertia about the body origin, in the
  body frame (10 per body).
* The load's parameters are ``[m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``: mass and the
  rotational inertia about its centre of mass in the load frame (7).
"""

__version__ = "0.1.0"
