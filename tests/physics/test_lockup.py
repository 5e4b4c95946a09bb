"""The lock-up clutch (docs/lockup.md): torques by hand, stick and release by hand, no
chatter, the energy balance with the clutch heat, the engine's inertia on the turbine."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hdtc_physics.driveline import Driveline
from hdtc_physics.lockup import (LockupClutch, holding_torque, slipping, static_locked_torque)
from hdtc_physics.lockup_stepping import LockupState, advance_engine_lockup, initial_lockup_state
from hdtc_physics.powertrain import VehicleSide

from support import build_paper_model

SIDE = build_paper_model(1.0)[0].engine_side
CLUTCH = SIDE.lockup
TURBINE = 300.0  # rad/s, held: a dynamometer behind the turbine


def reducer_torque(speed, fuel):
    engine_speed = SIDE.reducer.ratio * speed
    return SIDE.reducer.pump_side_torque(SIDE.engine.torque(engine_speed, fuel), engine_speed)


def test_default_capacity_is_one_and_a_half_times_the_engine_at_the_pump():
    """1.5 M_e,max i_r eta_r = 1.5 x 350.6 N.m x 0.35 x 0.96 = 176.7 N.m (docs/transmission.md: about 177)."""
    assert CLUTCH.torque_capacity == pytest.approx(1.5 * 350.6 * 0.35 * 0.96, rel=2e-4)
    assert CLUTCH.engage_time == 0.5


def test_engagement_follows_the_command_linearly_and_stops_there():
    clutch = LockupClutch(200.0, 0.5)
    assert clutch.engagement_after(0.0, 1.0, 0.1) == pytest.approx(0.2, abs=1e-15)
    assert clutch.engagement_after(0.0, 1.0, 0.7) == 1.0
    assert clutch.engagement_after(1.0, 0.0, 0.25) == pytest.approx(0.5, abs=1e-15)
    assert clutch.engagement_after(0.3, 0.3, 5.0) == 0.3
    engagement = 1.0
    for _ in range(10):  # ten steps of 0.05 s add up to the engage time: exactly open, not 1e-16 off
        engagement = clutch.engagement_after(engagement, 0.0, 0.05)
    assert engagement == 0.0
    assert clutch.time_to_reach(0.25, 1.0) == pytest.approx(0.375)


def test_slipping_torques_by_hand():
    """J1 dw_p/dt = M_r - M_p - M_c, M_T = k M_p + M_c with M_c = C sign(w_p - w_T)."""
    pump, fuel, capacity = 400.0, 0.8, 60.0
    pump_torque, converter_turbine = SIDE.converter.torques(pump, TURBINE)
    for direction in (1.0, -1.0):
        torques = slipping(SIDE, pump, TURBINE, fuel, capacity, direction)
        assert torques.clutch_torque == direction * capacity
        assert torques.turbine_torque == pytest.approx(converter_turbine + direction * capacity, rel=1e-15)
        expected = (reducer_torque(pump, fuel) - pump_torque - direction * capacity) / SIDE.inertia
        assert torques.pump_acceleration == pytest.approx(expected, rel=1e-14)


def test_stuck_the_converter_carries_nothing_and_the_engine_inertia_rides_on_the_turbine():
    """At w_p = w_T the converter's torques vanish (i = 1): M_T = M_r - J1 alpha_T."""
    assert SIDE.converter.torques(TURBINE, TURBINE) == pytest.approx((0.0, 0.0), abs=1e-9)
    assert static_locked_torque(SIDE, TURBINE, 0.7) == pytest.approx(reducer_torque(TURBINE, 0.7), abs=1e-9)
    assert holding_torque(SIDE, TURBINE, 0.7, 50.0) == pytest.approx(
        reducer_torque(TURBINE, 0.7) - SIDE.inertia * 50.0, abs=1e-9)


def test_release_when_the_falling_capacity_meets_the_engine_torque():
    """Stuck at a held turbine speed with the command set to 0: the capacity falls as
    C_max (1 - t/T_e) and the clutch must hold M_r (alpha_T = 0), so it releases at
    t = T_e (1 - M_r/C_max), and slips forward (the engine pushes)."""
    fuel = 1.0
    state = initial_lockup_state(TURBINE, TURBINE, 1.0)
    assert state.locked
    held = reducer_torque(TURBINE, fuel)
    expected = CLUTCH.engage_time * (1.0 - held / CLUTCH.torque_capacity)
    time = 0.0
    while state.locked:
        state = advance_engine_lockup(SIDE, CLUTCH, state, TURBINE, 0.0, fuel, 0.0, 0.05, 0.01, time)
        time += 0.05
    assert state.changed_at == pytest.approx(expected, abs=1e-9)
    assert state.direction == 1.0 and state.pump_speed > TURBINE


def stick_by_scipy(pump, fuel, command):
    """The slipping pump against a held turbine with the capacity ramping up, by scipy at
    rtol 1e-12, to the zero of the slip; states (w_p, clutch heat, engine work, converter loss)."""
    def capacity(t):
        return CLUTCH.capacity(CLUTCH.engagement_after(0.0, command, t))

    def rhs(t, y):
        torques = slipping(SIDE, y[0], TURBINE, fuel, capacity(t), 1.0)
        pump_torque, converter_turbine = SIDE.converter.torques(y[0], TURBINE)
        return [torques.pump_acceleration, torques.clutch_torque * (y[0] - TURBINE),
                reducer_torque(y[0], fuel) * y[0], pump_torque * y[0] - converter_turbine * TURBINE,
                torques.turbine_torque * TURBINE]

    def slip(_t, y):
        return y[0] - TURBINE

    slip.terminal, slip.direction = True, -1.0
    return solve_ivp(rhs, (0.0, 5.0), [pump, 0.0, 0.0, 0.0, 0.0], rtol=1e-12, atol=1e-12, events=slip,
                     method="DOP853")


def test_stick_at_the_zero_of_the_slip_and_the_energy_balance_with_the_clutch_heat():
    """From 420 rad/s against a turbine held at 300 rad/s at part throttle, the closing clutch
    pulls the pump down to the turbine and sticks there. The stick instant and the clutch heat of
    the FMU's stepping agree with scipy's (1e-6); over the engagement, the engine's work equals the
    change of the pump's kinetic energy plus the work into the turbine, the converter's loss and
    the clutch heat (1e-9 of the work)."""
    fuel, pump = 0.3, 420.0
    exact = stick_by_scipy(pump, fuel, 1.0)
    [stick_time] = exact.t_events[0]
    pump_end, heat, work, converter_loss, turbine_work = exact.y[:, -1]
    kinetic = 0.5 * SIDE.inertia * (pump_end**2 - pump**2)
    assert abs(work - kinetic - turbine_work - converter_loss - heat) <= 1e-9 * work
    assert heat > 0.0
    state = LockupState(pump, 0.0, False, 1.0, 0.0, 0.0)
    time = 0.0
    while not state.locked:
        state = advance_engine_lockup(SIDE, CLUTCH, state, TURBINE, 0.0, fuel, 1.0, 0.05, 0.005, time)
        time += 0.05
    assert state.changed_at == pytest.approx(stick_time, rel=1e-6)
    assert state.clutch_heat == pytest.approx(heat, rel=1e-6)
    assert state.pump_speed == TURBINE


def test_no_chatter_stuck_stays_stuck_and_released_stays_slipping():
    """Stuck with ample capacity through throttle changes: no release; released while opening:
    no second stick as the capacity falls to 0 (the slip only grows)."""
    state = initial_lockup_state(TURBINE, TURBINE, 1.0)
    for k in range(200):
        fuel = 0.5 + 0.5 * math.sin(k / 10.0)
        state = advance_engine_lockup(SIDE, CLUTCH, state, TURBINE + 2.0 * k * 0.05, 2.0, fuel, 1.0, 0.05, 0.01,
                                      k * 0.05)
        assert state.locked and abs(state.pump_speed - (TURBINE + 2.0 * (k + 1) * 0.05)) < 1e-9
    assert state.changed_at == -1.0
    events, held = [], state.pump_speed  # the turbine held where the ramp ended
    for k in range(60):
        before = state.locked
        state = advance_engine_lockup(SIDE, CLUTCH, state, held, 0.0, 1.0, 0.0, 0.05, 0.01, 10.0 + k * 0.05)
        if state.locked != before:
            events.append(state.changed_at)
    assert len(events) == 1 and not state.locked and state.engagement == 0.0


def test_open_clutch_is_the_converter_alone_bit_for_bit():
    """No capacity and none commanded: `advance_engine` itself (the paper's runs are unchanged)."""
    from hdtc_physics.stepping import advance_engine

    state = LockupState(380.0, 0.0, False, 1.0, 0.0, 0.0)
    ahead = advance_engine_lockup(SIDE, CLUTCH, state, TURBINE, 3.0, 0.9, 0.0, 0.05, 0.025)
    assert ahead.pump_speed == advance_engine(SIDE, 380.0, TURBINE, 3.0, 0.9, 0.05, 0.025)


@pytest.mark.parametrize("static_torque", [150.0, -40.0])
def test_added_inertia_solves_the_balance_with_the_real_turbine_torque(static_torque):
    """m delta a = F(M_s - J c a) - R with F through the driveline in the direction of power flow:
    the residual of the balance is 0 (1e-12) for power on and power off."""
    vehicle = build_paper_model(1.5)[0].vehicle_side
    speed, inertia = 20.0, 0.93
    acceleration = vehicle.acceleration(speed, static_torque, 0.02, 0.0, inertia)
    turbine_per_speed = vehicle.driveline.turbine_speed(1.0)
    real_torque = static_torque - inertia * turbine_per_speed * acceleration
    plain = vehicle.acceleration(speed, real_torque, 0.02, 0.0)  # the same car fed the real torque
    assert acceleration == pytest.approx(plain, rel=1e-12, abs=1e-12)
    assert abs(acceleration) < abs(vehicle.acceleration(speed, static_torque, 0.02, 0.0)) + 1e-12
