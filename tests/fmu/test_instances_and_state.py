"""Several instances in one process, FMU state round trips, and the FMUs' error handling."""
import math
import os
import shutil
import subprocess
import sys

import pytest
from fmpy.fmi2 import fmi2FMUstate

from hdtc.cosim.fmus import DISCARD_STATUS, FmuInstance
from hdtc.core.errors import SimulationError

STEP = 0.05


def vehicle_run(path, name, torque, steps=100, parameters=None):
    vehicle = FmuInstance(path, name)
    vehicle.instantiate(parameters or {})
    vehicle.exit_initialization()
    vehicle.set_values({"turbine_torque": torque})
    return vehicle


def engine_instance(path, name, parameters=None, turbine_speed=0.0):
    engine = FmuInstance(path, name)
    engine.instantiate({"initial_mode": "stall", **(parameters or {})})
    engine.set_values({"turbine_speed": turbine_speed})
    engine.exit_initialization()
    return engine


def advance(instance, steps, start=0):
    for k in range(start, start + steps):
        instance.do_step(k * STEP, STEP)
        instance.time = (k + 1) * STEP


def test_two_instances_of_each_fmu_do_not_interfere(fmus):
    engine_path, vehicle_path, _ = fmus
    slow = vehicle_run(vehicle_path, "slow", 40.0)
    fast = vehicle_run(vehicle_path, "fast", 120.0, parameters={"mass": 1500.0})
    full = engine_instance(engine_path, "full", turbine_speed=300.0)
    half = engine_instance(engine_path, "half", turbine_speed=300.0)
    half.set_values({"fuel_supply": 0.5})
    for k in range(200):  # interleaved stepping
        for instance in (slow, full, fast, half):
            instance.do_step(k * STEP, STEP)
    interleaved = [i.get_real(n) for i, n in ((slow, "vehicle_speed"), (fast, "vehicle_speed"),
                                              (full, "pump_speed"), (half, "pump_speed"))]
    for instance in (slow, fast, full, half):
        instance.close()
    alone = []
    for name, torque, parameters in (("slow", 40.0, None), ("fast", 120.0, {"mass": 1500.0})):
        vehicle = vehicle_run(vehicle_path, name + "2", torque, parameters=parameters)
        advance(vehicle, 200)
        alone.append(vehicle.get_real("vehicle_speed"))
        vehicle.close()
    for fuel in (1.0, 0.5):
        engine = engine_instance(engine_path, f"e{fuel}", turbine_speed=300.0)
        engine.set_values({"fuel_supply": fuel})
        advance(engine, 200)
        alone.append(engine.get_real("pump_speed"))
        engine.close()
    assert interleaved == alone, "results depend on other instances in the process"
    assert interleaved[0] < interleaved[1] and interleaved[3] < interleaved[2]


def test_many_instances_in_sequence(fmus):
    """pythonfmu 0.7.0 loses the script module after repeated instantiation unless held (slave.py)."""
    for k in range(12):
        vehicle = vehicle_run(fmus[1], f"again{k}", 70.0)
        vehicle.do_step(0.0, STEP)
        vehicle.close()


def test_state_round_trip_gives_identical_outputs(fmus):
    engine = engine_instance(fmus[0], "state", turbine_speed=200.0)
    engine.set_values({"turbine_acceleration": 30.0})
    outputs = ["pump_speed", "turbine_torque", "turbine_torque_rate", "pump_acceleration"]
    advance(engine, 20)
    state = engine.get_state()
    advance(engine, 10, start=20)
    first = [engine.get_real(n) for n in outputs]
    engine.set_state(state)
    engine.time = 20 * STEP
    advance(engine, 10, start=20)
    second = [engine.get_real(n) for n in outputs]
    engine.free_state(state)
    engine.close()
    assert first == second


def test_a_restored_state_reports_the_rates_it_was_saved_with(fmus):
    """The outputs after fmi2SetFMUstate are those at the save, also those that depend on the last
    step's length (speed_ratio_rate along the turbine inputs): a master that rejects a longer step
    and restores must see the rates of the step before it."""
    engine = engine_instance(fmus[0], "restored-rates", turbine_speed=200.0)
    engine.set_values({"turbine_acceleration": 30.0, "turbine_jerk": -5.0})
    outputs = ["speed_ratio", "speed_ratio_rate", "turbine_torque_rate", "pump_acceleration"]
    engine.do_step(0.0, 0.1)
    saved = engine.get_state()
    before = [engine.get_real(n) for n in outputs]
    engine.do_step(0.1, 0.4)  # a longer step, then rejected
    engine.set_state(saved)
    after = [engine.get_real(n) for n in outputs]
    engine.free_state(saved)
    engine.close()
    assert after == before


def test_serialized_state_restores_another_instance(fmus):
    vehicle = vehicle_run(fmus[1], "serial", 90.0)
    advance(vehicle, 40)
    slave = vehicle.slave
    state = slave.getFMUstate()
    data = slave.serializeFMUstate(state)
    advance(vehicle, 40, start=40)
    expected = vehicle.get_real("distance")
    other = vehicle_run(fmus[1], "serial2", 0.0)
    restored = other.slave.deSerializeFMUstate(data)
    other.slave.setFMUstate(restored)
    advance(other, 40, start=40)
    assert other.get_real("distance") == expected
    for instance in (vehicle, other):
        instance.close()


def initialization_error(path, parameters):
    instance = FmuInstance(path, "bad")
    try:
        instance.instantiate(parameters)
        with pytest.raises(SimulationError) as caught:
            instance.exit_initialization()
    finally:
        instance.close()
    return caught.value


@pytest.mark.parametrize("model, parameters, words", [
    ("Vehicle", {"mass": -1.0}, ["mass = -1: must be in [100, 100000] kg"]),
    ("Vehicle", {"planetary_efficiency": 1.2}, ["planetary_efficiency = 1.2: must be in (0, 1]"]),
    ("Vehicle", {"rotating_mass": "double"}, ["rotating_mass = 'double'", '"physical"']),
    ("Engine", {"coupling_start_speed_ratio": 0.95},
     ["coupling_start_speed_ratio = 0.95: must be <= 0.9", "highest speed ratio of the converter data"]),
    ("Engine", {"converter_file": "/nonexistent/converter.toml"},
     ["/nonexistent/converter.toml: no such data file"]),
    ("Engine", {"max_substep": 0.0}, ["max_substep = 0: must be > 0 s"]),
    ("Vehicle", {"initial_speed": float("nan")}, ["initial_speed = nan: must be finite"]),
])
def test_bad_parameters_are_rejected_at_initialization(fmus, model, parameters, words):
    error = initialization_error(fmus[0] if model == "Engine" else fmus[1], parameters)
    assert error.call == "fmi2ExitInitializationMode"
    assert error.status == 4, "pythonfmu 0.7.0 returns fmi2Fatal for any exception"
    text = " ".join(error.messages)
    for word in words:
        assert word in text, f"{word!r} not in the FMU log: {text}"


def test_bad_data_file_is_rejected(fmus, tmp_path):
    bad = tmp_path / "converter.toml"
    bad.write_text('[meta]\nkind = "hdtc-converter"\nschema_version = 1\n[converter]\nform = "lambda"\n')
    error = initialization_error(fmus[0], {"converter_file": str(bad)})
    assert f"{bad}: [converter] missing key 'lambda_speed_unit'" in " ".join(error.messages)


@pytest.mark.parametrize("name, value, words", [
    ("fuel_supply", math.nan, "input fuel_supply = nan: must be finite, >= 0, <= 1"),
    ("fuel_supply", 1.5, "input fuel_supply = 1.5: must be finite, >= 0, <= 1"),
    ("turbine_speed", math.inf, "input turbine_speed = inf: must be finite, >= -10000, <= 10000 rad/s"),
])
def test_impossible_inputs_discard_the_step_with_a_reason(fmus, name, value, words):
    engine = engine_instance(fmus[0], "inputs")
    engine.do_step(0.0, STEP)
    engine.set_values({name: value})
    with pytest.raises(SimulationError) as caught:
        engine.do_step(STEP, STEP)
    assert caught.value.status == DISCARD_STATUS
    assert words in " ".join(caught.value.messages)
    engine.set_values({name: 0.5})  # the instance stays usable
    engine.do_step(STEP, STEP)
    engine.close()


def test_a_step_that_does_not_continue_the_last_one_is_discarded(fmus):
    vehicle = vehicle_run(fmus[1], "time", 70.0)
    vehicle.do_step(0.0, STEP)
    with pytest.raises(SimulationError) as caught:
        vehicle.do_step(1.0, STEP)
    assert caught.value.status == DISCARD_STATUS
    assert "does not continue the last step, which ended at 0.05 s" in " ".join(caught.value.messages)
    vehicle.close()


def test_state_object_type(fmus):
    """The harness frees every state it takes (fmi2FMUstate pointers, not Python objects)."""
    engine = engine_instance(fmus[0], "ptr")
    state = engine.get_state()
    assert isinstance(state, fmi2FMUstate)
    engine.free_state(state)
    engine.close()


def test_outputs_follow_inputs_at_once_and_state_outputs_do_not_depend_on_them(fmus):
    """Feedthrough: a new turbine speed changes turbine_torque without a step; the pump speed
    (a state output) does not change with it."""
    engine = engine_instance(fmus[0], "feedthrough", turbine_speed=100.0)
    engine.do_step(0.0, STEP)
    pump_before = engine.get_real("pump_speed")
    torque_before = engine.get_real("turbine_torque")
    engine.set_values({"turbine_speed": 300.0})
    assert engine.get_real("turbine_torque") != torque_before
    assert engine.get_real("pump_speed") == pump_before
    engine.close()


def raw_call(instance, function, references, values=None):
    """Call fmi2GetReal/fmi2SetReal with raw value references; returns (status, values)."""
    import ctypes

    from fmpy.fmi2 import fmi2Real, fmi2ValueReference

    count = len(references)
    refs = (fmi2ValueReference * count)(*references)
    buffer = (fmi2Real * count)(*(values or [0.0] * count))
    status = instance.slave._functions[function](instance.component, refs, count, buffer)
    return status, list(buffer)


@pytest.mark.parametrize("call, references, message", [
    ("fmi2GetReal", [9999], "get: no variable has value reference 9999"),
    ("fmi2SetReal", [9999], "set: no variable has value reference 9999"),
    ("fmi2SetReal", ["vehicle_speed"], "set: vehicle_speed is an output; outputs cannot be set"),
])
def test_a_call_the_fmu_cannot_honour_is_refused_and_the_instance_stays_usable(fmus, call, references, message):
    """pythonfmu 0.7.0 cannot return fmi2Error (an exception is fmi2Fatal and leaves the instance
    unusable): the call is logged with status Error and ignored, and the next step is discarded
    with the reason; the steps after it work (docs/fmus.md)."""
    vehicle = vehicle_run(fmus[1], "refuse", 70.0)
    vehicle.do_step(0.0, STEP)
    speed = vehicle.get_real("vehicle_speed")
    references = [vehicle.value_reference(r) if isinstance(r, str) else r for r in references]
    status, values = raw_call(vehicle, call, references, [123.0])
    assert status == 0, "OK: pythonfmu has no fmi2Error for Python code"
    if call == "fmi2GetReal":
        assert math.isnan(values[0])
    assert any(message in m for m in vehicle.messages), list(vehicle.messages)
    assert vehicle.get_real("vehicle_speed") == speed, "the set was ignored"
    vehicle.time = STEP
    with pytest.raises(SimulationError) as caught:
        vehicle.do_step(STEP, STEP)
    assert caught.value.status == DISCARD_STATUS and "an earlier call was refused" in str(caught.value)
    for k in range(1, 5):  # usable afterwards
        vehicle.do_step(k * STEP, STEP)
    assert vehicle.get_real("vehicle_speed") > speed
    vehicle.close()


def test_a_fixed_parameter_set_after_initialization_is_refused(fmus):
    vehicle = vehicle_run(fmus[1], "fixed", 70.0)
    vehicle.set_values({"mass": 2000.0})
    assert any("mass: a fixed parameter cannot change after initialization" in m for m in vehicle.messages)
    assert vehicle.get_real("mass") == 1200.0
    with pytest.raises(SimulationError, match="an earlier call was refused"):
        vehicle.do_step(0.0, STEP)
    vehicle.do_step(0.0, STEP)
    vehicle.close()


def test_log_messages_reach_the_instance_that_logged_them(fmus, tmp_path):
    """Two instances: the one created first fails, and its message is its own (fmpy's logging
    proxy keeps one logger per process; the harness dispatches on componentEnvironment)."""
    first = engine_instance(fmus[0], "first")
    second = engine_instance(fmus[0], "second")
    first.set_values({"fuel_supply": 1.5})
    with pytest.raises(SimulationError) as caught:
        first.do_step(0.0, STEP)
    assert "input fuel_supply = 1.5" in str(caught.value)
    assert not any("fuel_supply" in m for m in second.messages)
    for instance in (first, second):
        instance.close()


def test_percent_signs_in_messages_arrive_intact(fmus, tmp_path):
    """FMU log messages are printf format strings: the FMUs escape "%"; a path with "%s" in it
    neither garbles the message nor crashes the host."""
    odd = tmp_path / "100%s %n%d"
    odd.mkdir()
    error = initialization_error(fmus[0], {"converter_file": str(odd / "converter.toml")})
    assert f"{odd}/converter.toml: no such data file" in " ".join(error.messages)


def test_closing_an_instance_twice_frees_it_once(fmus):
    """pythonfmu aborts on a second fmi2FreeInstance; the harness's close() frees once."""
    vehicle = vehicle_run(fmus[1], "twice", 70.0)
    vehicle.close()
    vehicle.close()


ONE_STEP = r"""
import sys
from hdtc.cosim.fmus import FmuInstance
vehicle = FmuInstance(sys.argv[1], "exit")
vehicle.instantiate({})
vehicle.exit_initialization()
vehicle.do_step(0.0, 0.1)
vehicle.close()
print("done")
"""


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_a_process_that_ran_an_fmu_exits_without_touching_freed_memory(fmus, tmp_path):
    """pythonfmu's library destructor resets a static that C++ has already destroyed at exit (a
    double free that sometimes aborts the process as it exits, "corrupted double-linked list").
    The harness resets it first (cosim.fmus.finalize_at_exit): memcheck finds no access to freed
    memory from finalizePythonInterpreter (without the reset it reports one, every time)."""
    completed = subprocess.run(["valgrind", "--error-limit=no", sys.executable, "-c", ONE_STEP, str(fmus[1])],
                               capture_output=True, text=True, timeout=600, env={**os.environ, "PYTHONMALLOC": "malloc"})
    assert completed.returncode == 0 and completed.stdout.strip() == "done", completed.stderr[-2000:]
    reports = [line for line in completed.stderr.splitlines() if "finalizePythonInterpreter" in line]
    assert reports == [], "\n".join(reports)


def test_the_speed_ratio_rate_is_the_speed_ratio_derivative_along_the_turbine_inputs(fmus):
    """After a step along the turbine-speed polynomial of its inputs (ω_T0, acceleration, jerk, jerk
    rate), the Engine's speed_ratio_rate is d(speed_ratio)/dt at the step's end: against a central
    difference of steps of h ± δ from one saved state (RK4 sub-steps of 1 ms: their error is ~1e-12)."""
    start, acceleration, jerk, jerk_rate, h, delta = 150.0, 20.0, -4.0, 3.0, 0.2, 1e-3
    engine = engine_instance(fmus[0], "ratio-rate", {"max_substep": 1e-3}, turbine_speed=start)
    saved = engine.get_state()

    def speed_ratio_after(length):
        engine.set_state(saved)
        engine.set_values({"turbine_speed": start, "turbine_acceleration": acceleration, "turbine_jerk": jerk,
                           "turbine_jerk_rate": jerk_rate})
        engine.do_step(0.0, length)
        engine.set_values({"turbine_speed": start + length * (acceleration + length * (jerk / 2 + length * jerk_rate / 6))})
        return engine.get_real("speed_ratio")

    expected = (speed_ratio_after(h + delta) - speed_ratio_after(h - delta)) / (2.0 * delta)
    speed_ratio_after(h)
    assert engine.get_real("speed_ratio_rate") == pytest.approx(expected, rel=1e-5)
    assert abs(expected) > 1e-3, "a test that moves the speed ratio"
    engine.free_state(saved)
    engine.close()


def test_the_shift_control_samples_along_its_derivative_inputs_and_names_the_first_decision(fmus):
    """One step over 40 sample instants with the vehicle speed as v0 + a t (its derivative input)
    decides the 1-2 upshift at the instant 40 one-period steps with the speed set at each instant
    do: the first m with v0 + a m T > v_up,1(phi = 1), by hand; decision_time names it. With the
    derivative 0 the speed is held over the step: no decision, decision_time -1."""
    from hdtc_physics.data import load_shift_schedule

    from support import DATA

    schedule_file = DATA / "shift_schedule.toml"
    upshift = load_shift_schedule(schedule_file).upshift_speed(1, 1.0)
    start, acceleration, period, count = upshift - 1.24, 0.5, 0.1, 40
    first = math.floor((upshift - start) / (acceleration * period)) + 1
    parameters = {"schedule_file": str(schedule_file), "sample_period": period}

    def instance(name):
        shift_control = FmuInstance(fmus[2], name)
        shift_control.instantiate(parameters)
        shift_control.set_values({"vehicle_speed": start, "fuel_supply": 1.0})
        shift_control.exit_initialization()
        return shift_control

    one_by_one = instance("one-by-one")
    decided = None
    for m in range(count):  # the inputs at each instant, the commands there, then the step
        one_by_one.set_values({"vehicle_speed": start + acceleration * m * period})
        if decided is None and one_by_one.get_value("gear_command") == 2:
            decided = m
        one_by_one.do_step(m * period, period)
    one_by_one.close()
    assert decided == first

    along = instance("along")
    saved = along.get_state()
    along.set_values({"vehicle_acceleration": acceleration})
    along.do_step(0.0, count * period)
    assert along.get_real("decision_time") == pytest.approx(first * period, abs=1e-12)
    assert along.get_value("gear_command") == 2
    along.set_state(saved)
    along.set_values({"vehicle_acceleration": 0.0})
    along.do_step(0.0, count * period)
    assert along.get_real("decision_time") == -1.0 and along.get_value("gear_command") == 1, "held: below v_up"
    along.free_state(saved)
    along.close()


def test_the_commands_at_a_sample_instant_follow_the_inputs_set_there(fmus):
    """Direct feedthrough at a sample instant: the gear command answers the vehicle speed set there
    at once, and again when it is set back; the step from the instant takes the sample the outputs
    last showed (a Gauss-Seidel host may set the next instant's inputs before it); between instants
    the command holds whatever the inputs do."""
    from hdtc_physics.data import load_shift_schedule

    from support import DATA

    schedule_file = DATA / "shift_schedule.toml"
    upshift = load_shift_schedule(schedule_file).upshift_speed(1, 1.0)
    shift_control = FmuInstance(fmus[2], "feedthrough")
    shift_control.instantiate({"schedule_file": str(schedule_file)})
    shift_control.set_values({"vehicle_speed": upshift - 1.0, "fuel_supply": 1.0})
    shift_control.exit_initialization()
    assert shift_control.get_value("gear_command") == 1
    shift_control.set_values({"vehicle_speed": upshift + 1.0})
    assert shift_control.get_value("gear_command") == 2, "decided at this instant, on the output here"
    shift_control.set_values({"vehicle_speed": upshift - 1.0})
    assert shift_control.get_value("gear_command") == 1, "nothing is taken until the step"
    shift_control.set_values({"vehicle_speed": upshift + 1.0})  # not read: the step takes the one shown
    shift_control.do_step(0.0, 0.05)
    assert shift_control.get_value("gear_command") == 1, "the step took the sample its outputs showed"
    shift_control.do_step(0.05, 0.05)
    assert shift_control.get_value("gear_command") == 2, "at the next instant, on the inputs there"
    shift_control.do_step(0.1, 0.05)
    shift_control.set_values({"vehicle_speed": upshift - 20.0})
    assert shift_control.get_value("gear_command") == 2, "between sample instants the command holds"
    shift_control.close()


def test_a_decision_delay_moves_the_command_by_whole_samples(fmus):
    """`decision_delay` = 0.2 s (two samples): the upshift decided at t = 0 is on the output from
    0.2 s on; a delay that is no whole number of samples is refused at initialization."""
    from hdtc_physics.data import load_shift_schedule

    from support import DATA

    schedule_file = DATA / "shift_schedule.toml"
    upshift = load_shift_schedule(schedule_file).upshift_speed(1, 1.0)
    shift_control = FmuInstance(fmus[2], "delayed")
    shift_control.instantiate({"schedule_file": str(schedule_file), "decision_delay": 0.2})
    shift_control.set_values({"vehicle_speed": upshift + 1.0, "fuel_supply": 1.0})
    shift_control.exit_initialization()
    gears = []
    for m in range(4):
        gears.append(shift_control.get_value("gear_command"))
        shift_control.do_step(m * 0.1, 0.1)
    shift_control.close()
    assert gears == [1, 1, 2, 2]
    assert "decision_delay = 0.15 s: must be a whole number of sample periods" in str(initialization_error(
        fmus[2], {"schedule_file": str(schedule_file), "decision_delay": 0.15}))
