"""Simulation: the elastic closed-chain plant, the one zero-order-hold loop and RK4 step every engine uses,
and the independent twins (MuJoCo, Pinocchio's constrained dynamics) that validate it."""

from daejnea.sim.integrator import rk4_step, zero_order_hold
from daejnea.sim.plant import ElasticPlant, SimulationResult

__all__ = ["ElasticPlant", "SimulationResult", "rk4_step", "zero_order_hold"]
