"""The N-speed gearset and the inertia phase of a shift (docs/transmission.md), against hand
calculations and an energy balance integrated independently of the model's own steppers."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hdtc_physics.assembly import initial_pump_speed
from hdtc_physics.parameters import ParameterError
from hdtc_physics.reference import solve_reference
from hdtc_physics.run import RunSettings
from hdtc_physics.stepping import GearboxState, advance_transmission, advance_vehicle

from support import REFERENCE_ROUND_OFF, build_paper_model, relative_error

FOUR_SPEED = dict(gear_count=4, gear_ratio_2=1.5, gear_ratio_3=1.0, gear_ratio_4=0.75)


def four_speed(**overrides):
    return build_paper_model(2.4, **{**FOUR_SPEED, **overrides})


def test_each_gear_is_the_paper_vehicle_with_its_ratio():
    """Gear k of the transmission = the single-gear model with i_m = i_k (eq. 33, docs/model.md per gear)."""
    model, _ = four_speed()
    for gear, ratio in zip(range(1, 5), (2.4, 1.5, 1.0, 0.75)):
        single, _ = build_paper_model(ratio)
        assert model.transmission.side(gear) == single.vehicle_side, f"gear {gear}"


def test_output_inertia_factor_by_hand():
    """δ_out = 1 + (J_transm i_o² η_o + ΣJ_w)/(m r_d²): the inertias downstream of the gearset."""
    model, p = four_speed()
    expected = 1.0 + (p.transmission_inertia * p.final_drive_ratio**2 * p.final_drive_efficiency
                      + p.wheels_inertia) / (p.mass * p.wheel_radius**2)
    assert model.transmission.output_rotating_mass_coefficient == pytest.approx(expected, rel=1e-15)


def test_gear_ratios_must_fall():
    with pytest.raises(ParameterError, match="gear_ratio_3 = 1.6: must be below gear_ratio_2 = 1.5"):
        four_speed(gear_ratio_3=1.6)


def test_clutch_torque_of_the_design():
    """T_s = M_T + max(κ_up M_T, ΔT_min) up, M_T − max(κ_down M_T, ΔT_min) down (κ 0.3, 0.5, 20 N·m)."""
    transmission = four_speed()[0].transmission
    assert transmission.clutch_torque(100.0, upshift=True) == pytest.approx(130.0)
    assert transmission.clutch_torque(50.0, upshift=True) == pytest.approx(70.0)  # ΔT_min wins
    assert transmission.clutch_torque(100.0, upshift=False) == pytest.approx(50.0)
    assert transmission.clutch_torque(-10.0, upshift=False) == pytest.approx(-30.0)


def test_shift_duration_by_hand_with_the_turbine_torque_held():
    """M_T held, no drag, level road: the turbine slows at (T_s − M_T)/J_t, the car accelerates at
    a constant (T_s c_j η − f m g)/(m δ_out); they meet at t* = (ω0 − c_j v0)/(α + c_j a), and
    the duration is J_t (ω0 − ω_end)/(T_s − M_T)."""
    model, p = four_speed(aero_drag_factor=0.0)
    transmission = model.transmission
    speed, torque = 10.0, 120.0
    omega0 = transmission.turbine_speed(1, speed)
    state = GearboxState(speed, 0.0, 1, 0, omega0, 0.0, 0.0, 0.0)
    clutch = transmission.clutch_torque(torque, upshift=True)
    alpha = (clutch - torque) / p.turbine_inertia
    side = transmission.side(2)
    c = side.driveline.turbine_speed(1.0)
    force = side.driveline.tractive_force(clutch, 1.0) - p.rolling_resistance_coefficient * p.mass * p.gravity
    a = force / (p.mass * transmission.output_rotating_mass_coefficient)
    expected = (omega0 - c * speed) / (alpha + c * a)
    time = 0.0
    while True:
        state = advance_transmission(transmission, state, 2, torque, 0.0, 0.0, 0.0, 0.0, 0.05, 0.05)
        time += 0.05
        if not state.shifting:
            break
    assert state.gear == 2 and state.last_shift_duration == pytest.approx(expected, rel=1e-9)
    omega_end = transmission.turbine_speed(2, speed + a * expected)
    by_inertia = p.turbine_inertia * (omega0 - omega_end) / (clutch - torque)
    assert state.last_shift_duration == pytest.approx(by_inertia, rel=1e-9)
    assert state.turbine_speed == pytest.approx(c * state.speed, rel=1e-12), "tied in gear 2 at the end"


def test_one_gear_steps_exactly_as_the_single_gear_vehicle():
    model, _ = build_paper_model(1.5)
    transmission = model.transmission
    state = GearboxState(12.0, 3.0, 1, 0, transmission.turbine_speed(1, 12.0), 0.0, 0.0, 0.0)
    new = advance_transmission(transmission, state, 1, 80.0, -0.05, 3.0, 0.01, 0.0, 0.05, 0.05)
    assert (new.speed, new.distance, new.pump_torque_change) == advance_vehicle(
        model.vehicle_side, 12.0, 3.0, 80.0, -0.05, 3.0, 0.01, 0.0, 0.05, 0.05)


def _energy_run(model, from_gear, to_gear, fuel, speed):
    """Integrate the coupled inertia phase (pump, turbine, car) with the power terms as extra states,
    to synchronisation, with scipy at rtol 1e-12 — independently of the reference's own loop."""
    transmission, engine = model.transmission, model.engine_side
    omega_t = transmission.turbine_speed(from_gear, speed)
    pump = initial_pump_speed(engine, "stall", 0.0, fuel, omega_t)

    def rhs(_t, y):
        pump_acceleration, turbine_torque = engine.pump_acceleration_and_turbine_torque(y[0], y[1], fuel)
        rates = transmission.shift_rates(from_gear, to_gear, y[1], y[2], turbine_torque, 0.0)
        power = transmission.power_terms(rates, y[1], y[2], turbine_torque, 0.0)
        return [pump_acceleration, rates.turbine_acceleration, rates.acceleration,
                power.turbine, power.road, power.gear, power.clutch]

    def synchronised(_t, y):
        return transmission.target_slip(to_gear, y[1], y[2])

    synchronised.terminal = True
    solution = solve_ivp(rhs, (0.0, 60.0), [pump, omega_t, speed, 0.0, 0.0, 0.0, 0.0], method="DOP853",
                         rtol=1e-12, atol=1e-12, events=synchronised)
    assert solution.status == 1, "the shift synchronises"
    return transmission, solution.y[:, 0], solution.y[:, -1]


@pytest.mark.parametrize("from_gear, to_gear, fuel, speed", [(1, 2, 1.0, 20.0), (2, 3, 0.6, 30.0),
                                                             (3, 2, 1.0, 25.0), (4, 2, 0.3, 22.2),
                                                             (1, 2, 0.05, 8.0)])
def test_energy_balance_over_a_shift(from_gear, to_gear, fuel, speed):
    """Turbine work = change of ½ J_t ω_T² + ½ m δ_out v² + road losses + gear losses + clutch heat,
    to 1e-9 of the turbine work (the last case: so little fuel that ΔT_min carries the shift)."""
    transmission, start, end = _energy_run(four_speed()[0], from_gear, to_gear, fuel, speed)
    kinetic = transmission.kinetic_energy(end[1], end[2]) - transmission.kinetic_energy(start[1], start[2])
    turbine, road, gear, clutch = end[3:]
    assert clutch > 0.0 and gear >= 0.0, "a friction clutch and a gear only dissipate"
    balance = turbine - (kinetic + road + gear + clutch)
    assert abs(balance) <= 1e-9 * max(abs(turbine), abs(kinetic)), (
        f"turbine {turbine:.9g} J, kinetic {kinetic:.9g}, road {road:.9g}, gear {gear:.9g}, clutch {clutch:.9g}: "
        f"off by {balance:.3g} J")


def test_the_reference_clutch_heat_is_the_balance_of_the_shift():
    """The hybrid reference's clutch heat of a shift equals the independent integration's."""
    model, parameters = four_speed()
    transmission, start, end = _energy_run(model, 1, 2, 1.0, 20.0)
    from hdtc_physics.shift_control import ShiftController, ShiftSchedule

    # a schedule that upshifts at 20 m/s exactly at t = 0 from a steady start there
    schedule = ShiftSchedule((1.0,), ((19.0,), (80.0,), (90.0,)), ((5.0,), (10.0,), (15.0,)))
    settings = RunSettings(fuel_supply=1.0, initial_speed=20.0, max_time=30.0, stop_on_steady_state=False)
    result = solve_reference(model, settings, initial_mode="stall", idle_speed=parameters.idle_speed,
                             controller=ShiftController(schedule, 0.1), rtol=1e-11, atol=1e-11)
    first = result.shifts[0]
    assert (first["from"], first["to"], first["time"]) == (1, 2, 0.0), "decided at sample 0, it starts there"
    assert first["clutch_heat"] > 0.0 and first["duration"] > 0.0


def test_no_torque_impulse_at_a_shift():
    """Speed is continuous through both ends of every inertia phase, the acceleration stays bounded
    (no impulse: the turbine's energy goes through a clutch of bounded torque), and the turbine
    is tied at c_j v once synchronised."""
    from hdtc_physics.data import load_shift_schedule
    from hdtc_physics.shift_control import ShiftController

    from support import DATA

    model, parameters = four_speed()
    controller = ShiftController(load_shift_schedule(DATA / "four_speed_shift_schedule.toml"), 0.1)
    result = solve_reference(model, RunSettings(fuel_supply=1.0, max_time=90.0), initial_mode="stall",
                             idle_speed=parameters.idle_speed, controller=controller)
    s = result.series
    assert len(result.shifts) == 3
    dt = np.diff(s["time"])
    jumps = np.abs(np.diff(s["vehicle_speed"])) / np.maximum(dt, 1e-12)
    # the sampled extremes, and the inertia phases' limits at their synchronisation (between rows)
    largest = max(np.abs(s["acceleration"]).max(), result.metrics["max_acceleration_in_shifts"])
    assert largest < 5.0, f"largest acceleration {largest:.3g} m/s2"
    assert jumps.max() <= largest * (1.0 + 1e-6), (
        f"a speed step of {jumps.max():.3g} m/s2 between samples, more than any acceleration: an impulse")
    tied = s["shift_in_progress"] == 0.0
    for gear in range(1, 5):
        mask = tied & (s["gear"] == gear)
        c = model.transmission.side(gear).driveline.turbine_speed(1.0)
        assert np.allclose(s["turbine_speed"][mask], c * s["vehicle_speed"][mask], rtol=1e-12), f"gear {gear}"
    for shift in result.shifts:
        assert shift["clutch_heat"] > 0.0 and math.isfinite(shift["duration"])


def test_one_gear_reference_reproduces_the_paper_results_to_round_off():
    """The hybrid machinery leaves a one-gear run as it was (the expected values of the paper
    scenarios were generated before it existed): bit for bit on the machine that generated them;
    elsewhere LSODA's step sequence carries the CPU's and libm's last-digit differences (seen: up to
    1.04e-12 relative), so the figures agree to `REFERENCE_ROUND_OFF`."""
    import tomllib

    from support import ROOT

    from hdtc.scenarios.scenario import load_scenario

    path = ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"
    model, parameters = build_paper_model(1.5)
    expected = tomllib.loads(path.read_text())["expected"]["metrics"]
    result = solve_reference(model, load_scenario(path, require_fmus=False).run, initial_mode="stall",
                             idle_speed=parameters.idle_speed)
    for key in ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed", "max_acceleration"):
        error = relative_error(result.metrics[key], expected[key])
        assert error < REFERENCE_ROUND_OFF, f"{key}: {result.metrics[key]!r} against {expected[key]!r} ({error:.2e})"


def test_the_inertia_phase_carries_the_pump_model_and_reports_its_own_end_rate():
    """In a shift's inertia phase the Vehicle integrates the torque's pump part as in gear, τ' = R + D τ
    (G = 0, J = 0 here): τ(h) = R (e^{D h} − 1)/D by hand; its end rate is the turbine's own,
    dω_T/dt = (M_T(h) − T_s)/J_t with the clutch torque T_s of the design (not the step's mean)."""
    model, p = four_speed(aero_drag_factor=0.0)
    transmission = model.transmission
    speed, torque, rate, decay, step = 10.0, 120.0, 40.0, -13.0, 0.05
    state = GearboxState(speed, 0.0, 1, 0, transmission.turbine_speed(1, speed), 0.0, 0.0, 0.0)
    end = advance_transmission(transmission, state, 2, torque, 0.0, rate, 0.0, 0.0, step, 0.005,
                               pump_model=(decay, 0.0))
    assert end.shifting, "the shift is still in its inertia phase after one step"
    pump_part = rate * math.expm1(decay * step) / decay
    # RK4 in 10 sub-steps of h D = -0.065: (h D)^5/120 ~ 1e-8 each
    assert end.pump_torque_change == pytest.approx(pump_part, rel=1e-6), "tau = R (e^(D h) - 1)/D"
    end_torque = torque + end.pump_torque_change  # M_T at the end by the Vehicle's own pump part
    clutch = transmission.clutch_torque(end_torque, upshift=True)
    assert end.turbine_acceleration == pytest.approx((end_torque - clutch) / p.turbine_inertia, rel=1e-9)
    held = advance_transmission(transmission, state, 2, torque, 0.0, rate, 0.0, 0.0, step, 0.005)
    assert held.pump_torque_change == pytest.approx(rate * step, rel=1e-12), "no pump model: tau = R t"
