"""The coupling algorithms of the power bond (docs/coupling.md): one small class per scheme behind
one interface, `step(t, h)`, as scipy's `integrate/_ivp` puts each method behind `OdeSolver.step`.

The bond joins the Engine and the Vehicle FMU, torque forward, speed back: the vehicle's
`turbine_speed` (no direct feedthrough) feeds the engine, the engine's `turbine_torque` (direct
feedthrough on the turbine speed) feeds the vehicle. A coupling holds the bond's ports and the
values the master saves and restores with the FMU states (`values`, `restore`); per step t_k → t_k+1:

* ``gauss-seidel``: the vehicle steps with M_T(t_k) held; the engine steps with the new ω_T(t_k+1) held;
* ``jacobi``: both step with the values of t_k, then exchange the outputs both have at t_k+1 (the
  engine's torque still from the turbine speed of t_k, as in libcosim's fixed-step algorithm);
* ``interface-jacobian`` (default): Gauss–Seidel, where the vehicle expands the turbine torque
  within its step from the engine's extra outputs (∂M_T/∂ω_T, the torque rate, the pump model and
  the curvatures), and the engine steps along the cubic Hermite through ω_T and dω_T/dt at both
  ends (or the linear ramp): second order instead of first; it also estimates each step's error;
* ``iterative``: the step repeated from saved FMU states with the torque and speed ramps of the
  previous pass, until the turbine torque at t_k+1 settles.
"""
from typing import Dict, Optional

from hdtc_physics.stepping import expanded_torque

from ..scenarios.scenario import Coupling
from .fmus import FmuInstance
from .system import BOND_RAMP, BOND_TORQUE


def bond_values(*values: float) -> tuple:
    """The values of BOND_TORQUE in its order, from the first; those not given are 0 (not sent)."""
    return values + (0.0,) * (len(BOND_TORQUE) - len(values))


class BondCoupling:
    """The power bond's ports and coupling values; a scheme's `step` takes both FMUs over one step."""

    uses_jacobian = False  # the vehicle integrates with the engine's interface Jacobian (and its inertia term)
    has_estimate = False   # `miss` estimates a step's coupling error
    # every output of a communication point is read before any input changes (textbook Jacobi):
    # a sampled FMU's commands are those on the inputs of the point before, and a command into the
    # engine does not re-send its torque; else the commands follow the inputs at the instant and
    # move the torque at once
    outputs_before_inputs = False

    def __init__(self, engine: FmuInstance, vehicle: FmuInstance, coupling: Coupling, carry_inertia: bool = True):
        self.engine, self.vehicle = engine, vehicle
        self.coupling = coupling
        self.engine_speed_in = engine.port(["turbine_speed"])
        self.engine_ramp_in = engine.port(list(BOND_RAMP))
        self.engine_out = engine.port(list(BOND_TORQUE) + ["pump_acceleration"])
        self.vehicle_torque_in = vehicle.port(list(BOND_TORQUE))
        self.vehicle_speed_out = vehicle.port(["turbine_speed"])
        self.vehicle_rate_out = vehicle.port(["turbine_speed", "turbine_acceleration"])
        self.vehicle_pump_part = vehicle.port(["turbine_torque_pump_change"])
        self.pump_model = coupling.pump_model  # the engine's linear pump model reaches the vehicle
        self.cubic = coupling.speed_interpolation == "cubic"  # the engine steps along the Hermite cubic
        self.carry_inertia = carry_inertia
        self.turbine_speed = 0.0
        self.torque = self.by_acceleration = self.pump_acceleration = 0.0
        self.sent = bond_values()
        self.ramp = 0.0  # the turbine speed's mean rate over the last step: the vehicle's α_0
        self.start_rate: Optional[float] = None  # dω_T/dt at the step's start (the vehicle's last end rate); None: a ramp
        self.along_cubic = False  # the last step was along the Hermite cubic (the engine's rates exact at its end)
        self.torque_scale = 1.0  # N·m: the largest turbine torque so far, the error test's floor

    def read_turbine_speed(self) -> float:
        """The vehicle's turbine speed now (at initialization: the start the engine settles at)."""
        self.turbine_speed = self.vehicle_speed_out.read()[0]
        return self.turbine_speed

    def hold_turbine_speed(self):
        """The engine's turbine speed input: the current one, held over its next step."""
        self.engine_speed_in.write((self.turbine_speed,))
        self.engine_ramp_in.write((0.0, 0.0, 0.0))

    def exchange(self):
        """Engine outputs at the current turbine speed → vehicle inputs; keeps the torque and the
        pump acceleration for the step and the stop test."""
        torque, jacobian, rate, by_acceleration, decay, by_turbine, *curvatures, pump_acceleration = \
            self.engine_out.read()
        self.torque, self.by_acceleration = torque, by_acceleration
        if not self.uses_jacobian:
            self.sent = bond_values(torque)
        elif self.pump_model:  # the pump model and the second-order expansion (docs/coupling.md)
            self.sent = bond_values(torque, jacobian, rate, by_acceleration if self.carry_inertia else 0.0, decay,
                                    by_turbine, *curvatures)
        else:
            self.sent = bond_values(torque, jacobian, rate, by_acceleration if self.carry_inertia else 0.0)
        self.vehicle_torque_in.write(self.sent)
        self.pump_acceleration = pump_acceleration

    def restart(self):
        """The turbine's rate jumped (a shift's start or end, an input event): the next step is along a ramp."""
        self.start_rate = None

    def values(self) -> tuple:
        """The coupling values at the start of a step (what `restore` and `miss` need)."""
        return (self.turbine_speed, self.torque, self.by_acceleration, self.pump_acceleration, self.sent,
                self.ramp, self.start_rate, self.along_cubic)

    def restore(self, values: tuple):
        (self.turbine_speed, self.torque, self.by_acceleration, self.pump_acceleration, self.sent,
         self.ramp, self.start_rate, self.along_cubic) = values

    def step(self, t: float, h: float) -> int:
        """Both FMUs from t to t + h; the FMU step passes it took."""
        raise NotImplementedError


class GaussSeidel(BondCoupling):
    def step(self, t: float, h: float) -> int:
        self.vehicle.do_step(t, h)
        self.turbine_speed = self.vehicle_speed_out.read()[0]
        self.engine_speed_in.write((self.turbine_speed,))
        self.engine.do_step(t, h)
        self.exchange()
        return 1


class Jacobi(BondCoupling):
    outputs_before_inputs = True

    def step(self, t: float, h: float) -> int:
        """Both step from t_k; then all outputs are read before any input changes, so the
        engine's torque at t_k+1 still reflects the turbine speed of t_k (classic Jacobi, as
        libcosim's fixed-step algorithm)."""
        self.vehicle.do_step(t, h)
        self.engine.do_step(t, h)
        self.turbine_speed = self.vehicle_speed_out.read()[0]
        self.exchange()
        self.engine_speed_in.write((self.turbine_speed,))
        return 1


class InterfaceJacobian(BondCoupling):
    uses_jacobian = True
    has_estimate = True

    def step(self, t: float, h: float) -> int:
        start_speed = self.turbine_speed
        self.vehicle.do_step(t, h)
        end_speed, end_rate = self.vehicle_rate_out.read()
        self.turbine_speed = end_speed
        self.ramp = ramp = (end_speed - start_speed) / h  # the vehicle's α_0 of the next step
        start_rate = self.start_rate
        self.along_cubic = start_rate is not None
        if self.along_cubic:
            # the cubic Hermite through (ω_T, dω_T/dt) at both ends, as its derivatives at the start
            self.engine_ramp_in.write((start_rate, 2.0 * (3.0 * ramp - 2.0 * start_rate - end_rate) / h,
                                       6.0 * (start_rate + end_rate - 2.0 * ramp) / (h * h)))
        else:
            self.engine_ramp_in.write((ramp, 0.0, 0.0))
        self.start_rate = end_rate if self.cubic else None
        self.engine.do_step(t, h)
        self.engine_speed_in.write((end_speed,))
        self.exchange()
        return 1

    def miss(self, start: tuple, h: float) -> float:
        """The step's error estimate: how far the turbine torque the engine now reports is from the
        torque the vehicle integrated with at the step's end (`expanded_torque` of Δω_T and the
        vehicle's pump part τ, + ∂M_T/∂α_T·Δα_T), relative to the torque (at least a tenth of the
        largest so far); `start`: the coupling values at the step's start. The miss is O(h²) at
        least: the expansion is exact to first order (to second in the speeds with the curvatures;
        the pump model is linear)."""
        turbine_speed, _, _, _, (torque, by_speed, _, by_acceleration, _, _, *curvatures), ramp, _, _ = start
        change = self.turbine_speed - turbine_speed
        pump_part = self.vehicle_pump_part.read()[0]
        predicted = expanded_torque(torque, by_speed, curvatures, change, pump_part) + by_acceleration * (
            change / h - ramp)
        self.torque_scale = max(self.torque_scale, abs(self.torque))
        return abs(self.torque - predicted) / max(abs(self.torque), 0.1 * self.torque_scale)


class Iterative(InterfaceJacobian):
    has_estimate = False

    def step(self, t: float, h: float) -> int:
        """Predict with the interface-Jacobian step, then correct with torque and speed ramps. With
        the lock-up stuck (the engine's inertia on the turbine) the prediction is kept: a torque
        ramp would carry the inertia torque a second time beside the inertia the Vehicle carries."""
        if self.by_acceleration != 0.0:
            return super().step(t, h)
        engine, vehicle, coupling = self.engine, self.vehicle, self.coupling
        start_speed, start_torque = self.turbine_speed, self.torque
        vehicle_state, engine_state = vehicle.get_state(), engine.get_state()
        try:
            super().step(t, h)
            passes = 1
            for _ in range(coupling.max_iterations - 1):
                previous = self.torque
                vehicle.set_state(vehicle_state)
                self.vehicle_torque_in.write(bond_values(start_torque, 0.0, (previous - start_torque) / h))
                vehicle.do_step(t, h)
                end_speed = self.vehicle_speed_out.read()[0]
                engine.set_state(engine_state)
                self.engine_speed_in.write((start_speed,))
                self.engine_ramp_in.write(((end_speed - start_speed) / h, 0.0, 0.0))
                engine.do_step(t, h)
                self.engine_speed_in.write((end_speed,))
                self.turbine_speed = end_speed
                self.exchange()
                self.along_cubic = False  # the corrector steps the Engine along the ramp
                passes += 1
                if abs(self.torque - previous) <= coupling.iteration_tolerance * (abs(self.torque) + 1.0):
                    break
        finally:
            vehicle.free_state(vehicle_state)
            engine.free_state(engine_state)
        return passes


SCHEMES: Dict[str, type] = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi, "interface-jacobian": InterfaceJacobian,
                            "iterative": Iterative}
