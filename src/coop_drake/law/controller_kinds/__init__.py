"""The registry of controller kinds: ``controller.kind`` → the law the controller system runs.

In the style of :mod:`scipy.integrate`'s ``solve_ivp`` methods: one base class,
:class:`~coop_drake.law.controller_kinds.base.ControllerLaw` (the one interface the
controller system calls), a file per kind, and :data:`CONTROLLER_KINDS`, the one mapping
from the name a scenario gives to the class. Adding a kind is one subclass (its
``kind`` name, :meth:`~coop_drake.law.controller_kinds.base.ControllerLaw.evaluate`, and,
if it has them, its own state, gains from the scenario and checks) and one entry in
``_KINDS`` below; the scenario's validation, the error for an unknown name, the
simulation, ``coop-drake control``, the ``baselines`` experiment and the docs' gain table
read the registry.
"""

from __future__ import annotations

from coop_drake.errors import GainError
from coop_drake.law.controller_kinds.adaptive import AdaptiveLaw
from coop_drake.law.controller_kinds.base import ControllerLaw, LawSetup
from coop_drake.law.controller_kinds.cartesian_impedance import CartesianImpedanceLaw
from coop_drake.law.controller_kinds.computed_torque_integral import ComputedTorqueIntegralLaw
from coop_drake.law.controller_kinds.pd_gravity import JointPdGravityLaw

__all__ = ["CONTROLLER_KINDS", "DEFAULT_CONTROLLER_KIND", "controller_kind", "ControllerLaw", "LawSetup",
           "AdaptiveLaw", "JointPdGravityLaw", "ComputedTorqueIntegralLaw", "CartesianImpedanceLaw"]

_KINDS = (AdaptiveLaw, JointPdGravityLaw, ComputedTorqueIntegralLaw, CartesianImpedanceLaw)

#: ``controller.kind`` name → its :class:`ControllerLaw` class, in the order the docs and the
#: ``baselines`` experiment list them.
CONTROLLER_KINDS: dict[str, type[ControllerLaw]] = {law.kind: law for law in _KINDS}

#: The kind of a scenario that names none: the paper's law.
DEFAULT_CONTROLLER_KIND = AdaptiveLaw.kind


def controller_kind(name: str, field: str = "controller.kind") -> type[ControllerLaw]:
    """The registered law class of ``name``.

    Raises:
        GainError: ``name`` is not registered; the message names ``field``, the value and the
            registered kinds.
    """
    try:
        return CONTROLLER_KINDS[name]
    except (KeyError, TypeError):
        raise GainError(f"{field} must be one of {', '.join(CONTROLLER_KINDS)}; got {name!r}") from None
