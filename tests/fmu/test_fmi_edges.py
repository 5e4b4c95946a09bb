"""The FMUs at the edges of FMI: huge communication steps, calls after fmi2Terminate, FMU states of
another model or of no model, inputs beyond their range, and steps that would end in NaN. Each is
refused with a logged reason (fmi2Discard at the next step), and the instance goes on as before."""
import json
import math
import subprocess
import sys

import pytest

from hdtc.cosim.fmus import DISCARD_STATUS, FmuInstance
from hdtc.core.errors import SimulationError

from support import ROOT, build_paper_model, relative_error

STEP = 0.1
TWO_GEARS = {"gear_count": 2, "planetary_ratio": 1.5, "gear_ratio_2": 1.0, "initial_speed": 10.0}

# One step in a fresh interpreter, so that a step that does not return in time is killed and fails
# the test instead of hanging it. Prints the step's status, its messages, its duration, whether the
# watched output kept its value, and the status of a short step after it.
ONE_LONG_STEP = r"""
import json, sys, time
from hdtc.cosim.fmus import FmuInstance
from hdtc.core.errors import SimulationError

path, parameters, inputs, step, watched = json.loads(sys.argv[1])
fmu = FmuInstance(path, "long")
fmu.instantiate(parameters)
fmu.set_values(inputs)
fmu.exit_initialization()
before = fmu.get_real(watched)


def status_of(call):
    try:
        call()
        return 0, []
    except SimulationError as error:
        return error.status, list(error.messages)


started = time.perf_counter()
status, messages = status_of(lambda: fmu.do_step(0.0, step))
seconds = time.perf_counter() - started
value = fmu.get_real(watched)
after, _ = status_of(lambda: fmu.do_step(0.0 if status else step, 0.1))
fmu.close()
print(json.dumps({"status": status, "messages": messages, "seconds": seconds, "before": before, "value": value,
                  "after": after}))
"""


def one_long_step(path, parameters, inputs, step, watched, timeout=120.0) -> dict:
    """`ONE_LONG_STEP` in a subprocess, killed after `timeout` s."""
    arguments = json.dumps([str(path), parameters, inputs, step, watched])
    completed = subprocess.run([sys.executable, "-c", ONE_LONG_STEP, arguments], capture_output=True, text=True,
                               timeout=timeout, cwd=ROOT)
    assert completed.returncode == 0, completed.stderr[-2000:]
    return json.loads(completed.stdout.splitlines()[-1])


def instance(path, name, parameters=None, inputs=None):
    fmu = FmuInstance(path, name)
    fmu.instantiate(parameters or {})
    fmu.set_values(inputs or {})
    fmu.exit_initialization()
    return fmu


def refused_step(fmu, time):
    """The messages of a do_step that must return fmi2Discard."""
    with pytest.raises(SimulationError) as caught:
        fmu.do_step(time, STEP)
    assert caught.value.status == DISCARD_STATUS
    return " ".join(caught.value.messages)


@pytest.mark.parametrize("model, parameters, inputs, step, watched, words", [
    (1, {}, {}, 1e6, "vehicle_speed",
     "would take 20000000 RK4 sub-steps of max_substep = 0.05 s (tolerance = 0; tolerance > 0 takes error-controlled"),
    (0, {}, {"turbine_speed": 300.0}, 1e6, "pump_speed", "would take 100000000 RK4 sub-steps of max_substep = 0.01 s"),
    (0, {"tolerance": 1e-8, "initial_lockup_engagement": 1.0}, {"turbine_speed": 300.0, "lockup_command": 1.0}, 1e6,
     "pump_speed", "would take 100000000 RK4 sub-steps of max_substep = 0.01 s (the lock-up clutch in use)"),
    (1, {**TWO_GEARS, "tolerance": 1e-8}, {"gear_command": 2}, 1e6, "vehicle_speed",
     "would take 20000000 RK4 sub-steps of max_substep = 0.05 s (a shift's inertia phase)"),
    (1, {}, {}, 5000.1, "vehicle_speed", "would take 100002 RK4 sub-steps"),  # just past the bound
    (2, {}, {"vehicle_speed": 20.0}, 1e9, "decision_time", "would take 10000000000 samples of sample_period = 0.1 s"),
])
def test_a_step_of_more_than_the_bound_is_refused_before_any_work(fmus, model, parameters, inputs, step, watched,
                                                                  words):
    """Error control (tolerance > 0) takes a step of any length in a few sub-steps; where the FMU
    takes a sub-step of max_substep after another (tolerance = 0, a shift's inertia phase, the
    lock-up clutch in use) or samples every sample_period, a step of more than 100000 of them is
    refused before any work: fmi2Discard naming the step and the bound, the state unchanged."""
    result = one_long_step(fmus[model], parameters, inputs, step, watched)
    text = " ".join(result["messages"])
    assert result["status"] == DISCARD_STATUS, text
    assert f"communication step {step:g} s {words}" in text and "more than the 100000 one step may take" in text
    assert result["seconds"] < 1.0, "refused before any work"
    assert result["value"] == result["before"], "the state as it was"
    assert result["after"] == 0, "a shorter step is taken"


@pytest.mark.parametrize("model, parameters, inputs, step, watched", [
    (1, {}, {}, 5000.0, "vehicle_speed"),  # 100000 RK4 sub-steps: the most one step takes
    (0, {}, {"turbine_speed": 300.0}, 1000.0, "pump_speed"),  # the same
    (2, {}, {"vehicle_speed": 20.0}, 10000.0, "decision_time"),  # 100000 samples
    (1, {"tolerance": 1e-8}, {}, 1e9, "vehicle_speed"),  # error-controlled: any length
])
def test_a_step_within_the_bound_is_taken_in_seconds(fmus, model, parameters, inputs, step, watched):
    result = one_long_step(fmus[model], parameters, inputs, step, watched)
    assert result["status"] == 0, result["messages"]
    assert result["seconds"] < 20.0, f"{result['seconds']:.1f} s for one step of {step:g} s"
    assert math.isfinite(result["value"])


@pytest.mark.parametrize("interval", [0.5, 10.0])
def test_the_default_experiments_at_long_output_intervals(fmus, interval):
    """What `fmpy simulate --output-interval` does: the Vehicle reaches the speed where its default
    70 N·m balances the road loads; the Engine holds its stall speed."""
    vehicle = instance(fmus[1], f"vehicle-{interval}")
    engine = instance(fmus[0], f"engine-{interval}")
    for fmu, stop in ((vehicle, 500.0), (engine, 60.0)):
        for k in range(round(stop / interval)):
            fmu.do_step(k * interval, interval)
    model, _ = build_paper_model()
    assert relative_error(vehicle.get_real("vehicle_speed"), model.vehicle_side.steady_speed(70.0, 0.0)) < 2e-4
    assert abs(engine.get_real("pump_acceleration")) < 1e-2
    for fmu in (vehicle, engine):
        fmu.close()


def test_after_terminate_only_gets_states_reset_and_free_are_allowed(fmus):
    """FMI 2.0's state machine: after fmi2Terminate a do_step or a set is refused (logged with
    status Error; the step fmi2Discard), the final values can still be read, and fmi2Reset gives an
    instance that initializes and steps again."""
    vehicle = instance(fmus[1], "terminated")
    for k in range(5):
        vehicle.do_step(k * STEP, STEP)
    speed = vehicle.get_real("vehicle_speed")
    vehicle.slave.terminate()
    assert "fmi2DoStep: after fmi2Terminate only gets, FMU states, fmi2Reset and fmi2FreeInstance are allowed" in \
        refused_step(vehicle, 5 * STEP)
    vehicle.set_values({"turbine_torque": 200.0})
    assert "set: after fmi2Terminate only gets" in vehicle.messages[-1]
    assert vehicle.get_real("turbine_torque") == 70.0, "the set was ignored"
    assert vehicle.get_real("vehicle_speed") == speed, "the final values can be read"
    vehicle.free_state(vehicle.get_state())
    vehicle.slave.reset()
    vehicle.slave.setupExperiment(startTime=0.0)
    vehicle.slave.enterInitializationMode()
    vehicle.exit_initialization()
    assert vehicle.get_real("vehicle_speed") == 0.0, "reset: the initial state"
    for k in range(5):
        vehicle.do_step(k * STEP, STEP)
    assert vehicle.get_real("vehicle_speed") == speed
    vehicle.close()


def set_state(fmu, state) -> int:
    return fmu.slave._functions["fmi2SetFMUstate"](fmu.component, state)


@pytest.mark.parametrize("source, words", [
    ("engine state", "fmi2SetFMUstate: a state of the Engine FMU, not of this Vehicle; the state is ignored"),
    ("serialized engine state", "fmi2SetFMUstate: a state of the Engine FMU, not of this Vehicle"),
    (b"garbage", "fmi2SetFMUstate: the serialized bytes are not an FMU state (Expecting value"),
    (b"\xff\xfe", "fmi2SetFMUstate: the serialized bytes are not an FMU state ('utf-8' codec can't decode"),
    (b'{"values": {}}', "fmi2SetFMUstate: not a state of the Vehicle FMU (it has no model tag)"),
    (b'{"model": "Vehicle", "values": {"mass": 1}, "time": 0, "initialized": true}',
     "fmi2SetFMUstate: its variables are not those of this Vehicle (missing: ['aero_drag_factor'"),
])
def test_a_state_of_another_model_or_of_none_is_refused_with_the_reason(fmus, source, words):
    """fmi2SetFMUstate with an Engine's state, or fmi2DeSerializeFMUstate of bytes that are no
    Vehicle state: logged with status Error naming what the state is, ignored (the Vehicle goes on
    from its own state, as if it had not been called), and the next do_step returns fmi2Discard."""
    alone, vehicle = instance(fmus[1], "alone"), instance(fmus[1], "restored")
    engine = instance(fmus[0], "engine", inputs={"turbine_speed": 300.0})
    for fmu in (alone, vehicle):
        fmu.do_step(0.0, STEP)
    if isinstance(source, bytes):
        owner, state = vehicle, vehicle.slave.deSerializeFMUstate(source)
    else:
        owner, state = engine, engine.get_state()
        if source.startswith("serialized"):
            saved = state
            owner, state = vehicle, vehicle.slave.deSerializeFMUstate(engine.slave.serializeFMUstate(saved))
            engine.free_state(saved)
    assert set_state(vehicle, state) == 0, "OK: pythonfmu has no fmi2Error for Python code"
    owner.free_state(state)
    assert words in vehicle.messages[-1]
    assert vehicle.get_real("vehicle_speed") == alone.get_real("vehicle_speed")
    assert f"an earlier call was refused: {words}" in refused_step(vehicle, STEP)
    for k in range(1, 10):
        for fmu in (alone, vehicle):
            fmu.do_step(k * STEP, STEP)
    assert vehicle.get_real("distance") == alone.get_real("distance")
    for fmu in (alone, vehicle, engine):
        fmu.close()


def test_an_out_of_range_input_is_refused_and_the_instance_recovers(fmus):
    """turbine_speed = 1e9 rad/s (its range is +-1e4): the set is refused at once with the reason
    and ignored, so the outputs read after it are those of the last valid input, not NaN; the next
    do_step returns fmi2Discard naming it; with a valid input the Engine steps on exactly as one
    that never saw the bad value."""
    clean, engine = (instance(fmus[0], name, inputs={"turbine_speed": 100.0}) for name in ("clean", "refused"))
    for fmu in (clean, engine):
        fmu.do_step(0.0, STEP)
    torque = engine.get_real("turbine_torque")
    engine.set_values({"turbine_speed": 1e9})
    reason = "input turbine_speed = 1000000000.0: must be finite, >= -10000, <= 10000 rad/s"
    assert f"set: {reason} (ignored: turbine_speed stays 100.0)" in engine.messages[-1]
    assert engine.get_real("turbine_torque") == torque
    assert f"an earlier call was refused: set: {reason}" in refused_step(engine, STEP)
    for k in range(1, 10):
        for fmu in (clean, engine):
            fmu.set_values({"turbine_speed": 100.0 + 20.0 * k})
            fmu.do_step(k * STEP, STEP)
    outputs = ("pump_speed", "turbine_torque", "pump_acceleration")
    assert [engine.get_real(name) for name in outputs] == [clean.get_real(name) for name in outputs]
    for fmu in (clean, engine):
        fmu.close()


@pytest.mark.parametrize("model, start, overflowing, valid, watched", [
    (0, {"turbine_speed": 100.0}, {"turbine_acceleration": 1e12}, {"turbine_acceleration": 0.0}, "state.pump_speed"),
    (1, {}, {"turbine_torque": 1e308}, {"turbine_torque": 70.0}, "state.speed"),
])
def test_a_step_that_would_end_in_nan_is_discarded_and_the_state_kept(fmus, model, start, overflowing, valid, watched):
    """Inputs without a physical bound (a turbine acceleration, a turbine torque) so large that the
    integration overflows: fmi2Discard with the reason, the state as before the step, and the steps
    after a valid input as those of an instance that never took the failed one."""
    clean, fmu = (instance(fmus[model], name, inputs=start) for name in ("clean", "overflowing"))
    output = "pump_speed" if model == 0 else "vehicle_speed"
    before = fmu.get_real(output)
    fmu.set_values(overflowing)
    assert f"the step would end with {watched} = nan, so it is not taken" in refused_step(fmu, 0.0)
    assert fmu.get_real(output) == before
    fmu.set_values(valid)
    for k in range(10):
        for each in (clean, fmu):
            each.do_step(k * STEP, STEP)
    assert fmu.get_real(output) == clean.get_real(output)
    for each in (clean, fmu):
        each.close()


def test_a_state_saved_before_initialization_restores_the_instance_to_then(fmus):
    """fmi2GetFMUstate is allowed from instantiation on (it was fmi2Fatal before initialization);
    restored, that state asks for initialization again, after which the Engine steps as a fresh one."""
    fresh = instance(fmus[0], "fresh", inputs={"turbine_speed": 200.0})
    engine = FmuInstance(fmus[0], "restored")
    engine.instantiate({})
    engine.set_values({"turbine_speed": 200.0})
    saved = engine.get_state()
    engine.exit_initialization()
    for k in range(5):
        engine.do_step(k * STEP, STEP)
    engine.set_state(saved)
    engine.free_state(saved)
    assert "do_step before initialization" in refused_step(engine, 0.0)
    engine.exit_initialization()
    for k in range(5):
        for fmu in (fresh, engine):
            fmu.do_step(k * STEP, STEP)
    assert engine.get_real("pump_speed") == fresh.get_real("pump_speed")
    for fmu in (fresh, engine):
        fmu.close()
