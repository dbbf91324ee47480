"""Simulation, by concept: what the plant is assembled from (:mod:`~daejnea.sim.assembly`), its dynamics
(:mod:`~daejnea.sim.plant`), the one zero-order-hold loop and RK4 step every engine uses and the plant's
simulation (:mod:`~daejnea.sim.loop`), the sensing and actuation chain (:mod:`~daejnea.sim.sensing`) and the
independent twins (MuJoCo, Pinocchio's constrained dynamics) that validate it (:mod:`~daejnea.sim.twins`)."""

from daejnea.sim.loop import SimulationResult, rk4_step, zero_order_hold
from daejnea.sim.plant import ElasticPlant

__all__ = ["ElasticPlant", "SimulationResult", "rk4_step", "zero_order_hold"]
