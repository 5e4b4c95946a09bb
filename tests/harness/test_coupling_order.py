"""Which step's output each input saw, for each coupling scheme, with two stand-in slaves.

Step n goes from t_n to t_n+1. A stand-in's outputs after its step n carry the number n, so the
inputs recorded at each doStep show where they came from:

    vehicle   ──turbine_speed = 1000 + n──▶   engine
    vehicle   ◀──turbine_torque = 2000 + n──   engine   (+ Jacobian 3000 + n, rate 4000 + n)

    Gauss–Seidel:        V(n) sees M_T from E(n−1);  E(n) sees ω_T from V(n)
    Jacobi:              V(n) sees M_T from E(n−1);  E(n) sees ω_T from V(n−1)
    interface Jacobian:  V(n) sees M_T, J, R (and the pump model D, G) from E(n−1);
                         E(n) ramps ω_T from V(n−1) to V(n)
"""
from dataclasses import replace
from types import SimpleNamespace

import pytest

from hdtc.core.errors import SimulationError
from hdtc.cosim.master import run_cosimulation
from hdtc.scenarios.scenario import load_scenario
from hdtc_fmi.variables import ENGINE_VARIABLES, VEHICLE_VARIABLES

from support import ROOT

H = 0.5
STEPS = 6


class StandInPort:
    def __init__(self, slave, names):
        self.slave, self.names = slave, names

    def read(self):
        return [self.slave.values.get(name, 0.0) for name in self.names]

    def write(self, values):
        self.slave.values.update(zip(self.names, values))


class StandIn:
    """Records its inputs at each doStep; its outputs after step n encode n."""

    def __init__(self, table, inputs_seen, outputs, fail_at=None):
        self.variables = {v.name: SimpleNamespace(causality=v.causality, unit=v.unit, type=v.type) for v in table}
        self.path = SimpleNamespace(name="stand-in")
        self.inputs_seen, self.outputs = inputs_seen, outputs
        self.values = {name: base - 1 for name, base in outputs.items()}  # "step −1": the initial values
        self.values.update(acceleration=1.0, pump_acceleration=1.0)
        self.seen, self.steps, self.fail_at = [], 0, fail_at
        self.time, self.warnings = 0.0, []

    def port(self, names, kind="Real"):
        return StandInPort(self, names)

    def instantiate(self, parameters):
        pass

    def exit_initialization(self):
        pass

    def do_step(self, time, step):
        if self.steps == self.fail_at:
            raise SimulationError("stand-in", time, "fmi2DoStep", 2, ["stand-in gives up"])
        assert time == pytest.approx(self.steps * H) and step == H
        self.seen.append({name: self.values.get(name) for name in self.inputs_seen})
        self.values.update({name: base + self.steps for name, base in self.outputs.items()})
        self.steps += 1

    def close(self):
        pass


PUMP_MODEL = ("turbine_torque_rate_decay", "turbine_torque_rate_turbine_derivative", "turbine_torque_pump_curvature",
              "turbine_torque_cross_curvature", "turbine_torque_speed_curvature")


def run(scheme, fail_at=None, pump_model=True, speed_interpolation="linear"):
    scenario = load_scenario(ROOT / "scenarios" / "paper" / "fuel100_im1.toml")
    scenario = replace(scenario, coupling=replace(scenario.coupling, scheme=scheme, communication_step=H, step_control="fixed",
                                                  pump_model=pump_model, speed_interpolation=speed_interpolation),
                       run=replace(scenario.run, max_time=STEPS * H))
    engine = StandIn(ENGINE_VARIABLES, ("turbine_speed", "turbine_acceleration", "turbine_jerk", "turbine_jerk_rate"),
                     {"turbine_torque": 2000.0, "turbine_torque_speed_derivative": 3000.0,
                      "turbine_torque_rate": 4000.0, "turbine_torque_rate_decay": 5000.0,
                      "turbine_torque_rate_turbine_derivative": 6000.0, "turbine_torque_pump_curvature": 8000.0,
                      "turbine_torque_cross_curvature": 9000.0, "turbine_torque_speed_curvature": 10000.0},
                     fail_at=fail_at)
    vehicle = StandIn(VEHICLE_VARIABLES, ("turbine_torque", "turbine_torque_speed_derivative", "turbine_torque_rate")
                      + PUMP_MODEL, {"turbine_speed": 1000.0, "turbine_acceleration": 7000.0})
    result = run_cosimulation(scenario, instances=(engine, vehicle))
    return result, engine.seen, vehicle.seen


def test_gauss_seidel_engine_sees_the_new_turbine_speed():
    _, engine, vehicle = run("gauss-seidel")
    for n in range(STEPS):
        assert vehicle[n]["turbine_torque"] == 2000 + n - 1, f"vehicle step {n}"
        assert vehicle[n]["turbine_torque_speed_derivative"] == 0.0, "plain coupling: no Jacobian"
        assert engine[n]["turbine_speed"] == 1000 + n, f"engine step {n}"
        assert engine[n]["turbine_acceleration"] == 0.0


def test_jacobi_both_see_the_previous_values():
    _, engine, vehicle = run("jacobi")
    for n in range(STEPS):
        assert vehicle[n]["turbine_torque"] == 2000 + n - 1, f"vehicle step {n}"
        assert engine[n]["turbine_speed"] == 1000 + n - 1, f"engine step {n}"


def test_interface_jacobian_passes_jacobian_and_ramp():
    _, engine, vehicle = run("interface-jacobian")
    for n in range(STEPS):
        assert (vehicle[n]["turbine_torque"], vehicle[n]["turbine_torque_speed_derivative"],
                vehicle[n]["turbine_torque_rate"]) == (2000 + n - 1, 3000 + n - 1, 4000 + n - 1), f"vehicle step {n}"
        assert [vehicle[n][name] for name in PUMP_MODEL] == [base + n - 1 for base in (5000, 6000, 8000, 9000, 10000)], (
            f"vehicle step {n}: the pump model and the second-order expansion")
        assert engine[n]["turbine_speed"] == 1000 + n - 1, "the ramp starts at the old speed"
        assert engine[n]["turbine_acceleration"] == pytest.approx(((1000 + n) - (1000 + n - 1)) / H)


def test_interface_jacobian_passes_the_cubic_turbine_speed():
    """With the cubic the engine gets the Hermite through (ω_T, dω_T/dt) at both ends as its
    derivatives at the start: α = the rate the vehicle reported after its previous step, j and r
    from the new end speed and end rate; the first step has no start rate and gets the ramp."""
    _, engine, _ = run("interface-jacobian", speed_interpolation="cubic")
    assert (engine[0]["turbine_acceleration"], engine[0]["turbine_jerk"], engine[0]["turbine_jerk_rate"]) == (
        pytest.approx(1.0 / H), 0.0, 0.0), "the first step: the ramp"
    for n in range(1, STEPS):
        start_rate, end_rate, ramp = 7000 + n - 1, 7000 + n, 1.0 / H  # the stand-in's speed rises by 1 a step
        assert engine[n]["turbine_acceleration"] == start_rate, f"engine step {n}"
        assert engine[n]["turbine_jerk"] == pytest.approx(2.0 * (3.0 * ramp - 2.0 * start_rate - end_rate) / H)
        assert engine[n]["turbine_jerk_rate"] == pytest.approx(6.0 * (start_rate + end_rate - 2.0 * ramp) / H ** 2)
        h = H  # the cubic meets the end speed and both rates
        speed = start_rate * h + engine[n]["turbine_jerk"] * h * h / 2 + engine[n]["turbine_jerk_rate"] * h ** 3 / 6
        assert speed == pytest.approx(1.0), "ω_T(h) − ω_T0 is the vehicle's step"
        assert start_rate + engine[n]["turbine_jerk"] * h + engine[n]["turbine_jerk_rate"] * h * h / 2 == \
            pytest.approx(end_rate)


@pytest.mark.parametrize("scheme, pump_model", [("interface-jacobian", False), ("gauss-seidel", True),
                                                ("jacobi", True)])
def test_without_the_pump_model_the_vehicle_gets_none(scheme, pump_model):
    """`pump_model = false`, and the plain schemes whatever it says: D = G = 0 and no curvature reach
    the vehicle (the first-order expansion alone, as from a master that leaves these inputs unconnected)."""
    _, _, vehicle = run(scheme, pump_model=pump_model)
    for n in range(STEPS):
        assert [vehicle[n][name] for name in PUMP_MODEL] == [0.0] * 5, f"vehicle step {n}"


def test_time_is_a_step_count_and_records_are_complete():
    result, engine, vehicle = run("gauss-seidel")
    assert result.complete and result.communication_steps == STEPS
    assert list(result.series["time"]) == [k * H for k in range(STEPS + 1)]


def test_a_failing_step_stops_the_run_and_keeps_partial_results():
    result, engine, _ = run("gauss-seidel", fail_at=3)
    assert not result.complete
    assert "stand-in: fmi2DoStep at t = 1.5 s returned Discard: stand-in gives up" in result.error
    assert list(result.series["time"]) == [0.0, 0.5, 1.0, 1.5], "the samples up to the failure are kept"
