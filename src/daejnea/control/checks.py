"""What every controller checks of what it is given: a closed-chain system, and a plan on its control period."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from daejnea.core.errors import ParameterError

if TYPE_CHECKING:
    from daejnea.system import ClosedChainSystem

__all__ = ["closed_chain", "control_period"]


def closed_chain(system: Any, who: str, *, elastic: bool = False) -> ClosedChainSystem:
    """``system`` if it is a :class:`~daejnea.system.ClosedChainSystem` (with the joint stiffness K when
    ``elastic``), else a :class:`ParameterError` naming the controller ``who``."""
    from daejnea.system import ClosedChainSystem

    if not isinstance(system, ClosedChainSystem):
        raise ParameterError(f"system: expected a ClosedChainSystem (DualArm.closed_chain()), got "
                             f"{type(system).__name__}")
    if elastic and system.K is None:
        raise ParameterError(f"{system.name}: the {who} needs the joint stiffness K")
    return system


def control_period(plan, dt: float, who: str) -> float:
    """The control period ``dt`` [s] as a float, checked to be the plan's sampling step (to 1e-9 relative)."""
    t = np.asarray(plan.t, float)
    if t.size < 2 or abs((t[1] - t[0]) - dt) > 1e-9 * max(dt, 1.0):
        raise ParameterError(f"{who}: the plan's step {t[1] - t[0] if t.size > 1 else None} s is not "
                             f"the control period dt = {dt} s")
    return float(dt)
