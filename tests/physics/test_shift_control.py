"""The shift logic (docs/transmission.md): hysteresis, minimum time in gear, kick-down, decisions
acting at their sample (or a decision delay later), the schedule files and the shift map."""
import pytest

from hdtc_physics.data import DataError, format_shift_schedule, load_shift_schedule
from dataclasses import replace

from hdtc_physics.shift_control import LockupSchedule, ShiftController, ShiftSchedule, delay_samples
from hdtc_physics.shift_map import gear_speed_limit, shift_map, upshift_speed
from hdtc_physics.road_tests import steady_dynamic_factor

from support import DATA, build_paper_model

# three gears; lines at fuel 0 and 1: up 1-2 from 10 to 20 m/s, 2-3 from 20 to 40; down at half
SCHEDULE = ShiftSchedule(fuel_supply=(0.0, 1.0), upshift=((10.0, 20.0), (20.0, 40.0)),
                         downshift=((5.0, 10.0), (10.0, 20.0)), min_time_in_gear=1.0, kick_down_fuel_rise=0.3)
PERIOD = 0.1


def drive(speeds, fuels=None, shifting=None, gear=1, fuel0=None, delay=0):
    """Sample the controller along speed (and fuel, shift-in-progress) sequences; the output gear
    after each sample (with a decision delay of `delay` samples)."""
    controller = ShiftController(SCHEDULE, PERIOD, delay)
    state = controller.initial_state(gear, fuel0)
    outputs = []
    for k, speed in enumerate(speeds):
        state = controller.sample(state, speed, 0.5 if fuels is None else fuels[k],
                                  False if shifting is None else shifting[k])
        outputs.append(state.output_gear)
    return outputs


def test_lines_are_piecewise_linear_in_fuel_and_held_beyond():
    assert SCHEDULE.upshift_speed(1, 0.5) == pytest.approx(15.0)
    assert SCHEDULE.upshift_speed(2, 0.25) == pytest.approx(25.0)
    assert SCHEDULE.downshift_speed(1, 1.5) == pytest.approx(10.0)


def test_upshift_at_the_first_sample_above_the_line():
    """At fuel 0.5 the 1-2 line is 15 m/s: decided at the first sample above it, on the output there."""
    speeds = [14.0, 14.9, 15.1, 15.2, 15.3]
    assert drive(speeds) == [1, 1, 2, 2, 2]


def test_a_decision_delay_moves_every_output_by_its_samples():
    """With a latency of d samples the same decision reaches the output d samples later (d = 1: the
    one-sample delay of the controller before 2026-12-22)."""
    speeds = [14.0, 14.9, 15.1, 15.2, 15.3, 15.4]
    assert drive(speeds, delay=1) == [1, 1, 1, 2, 2, 2]
    assert drive(speeds, delay=3) == [1, 1, 1, 1, 1, 2]


def test_hysteresis_no_hunting_between_the_lines():
    """Speed wandering between the downshift (7.5) and upshift (15) lines at fuel 0.5 keeps the gear."""
    wander = [8.0, 14.0, 9.0, 14.5, 7.6, 14.9] * 10
    assert set(drive(wander, gear=1)) == {1}
    assert set(drive(wander, gear=2)) == {2}


def test_a_speed_exactly_on_a_line_keeps_the_gear_and_the_lockup_command():
    """Strict thresholds (docs/transmission.md): at fuel 0.5 the 1-2 line is 15 m/s and the 1-2 down
    line 7.5 m/s; exactly on them nothing shifts, a hair beyond them it does; the lock-up likewise
    at its close (30 m/s, 0.85) and open (25 m/s, 0.8) values; the kick-down's fuel rise counts at
    its threshold."""
    assert drive([15.0] * 3) == [1, 1, 1] and drive([15.0 + 1e-9]) == [2]
    assert drive([7.5] * 3, gear=2) == [2, 2, 2] and drive([7.5 - 1e-9], gear=2) == [1]
    assert lockup_commands([(30.0, 0.9), (31.0, 0.85)]) == [0.0, 0.0]
    assert lockup_commands([(31.0, 0.9), (25.0, 0.9), (31.0, 0.8)]) == [1.0, 1.0, 1.0]
    # at 10 m/s and fuel 0.5 both down lines (12.5 and 25 m/s) are above: a kick-down drops to 1st,
    # the normal rule one gear
    assert kick(10.0, [0.5], 0.2) == [1], "a rise of exactly kick_down_fuel_rise (0.3) kicks down"
    assert kick(10.0, [0.5], 0.2 + 1e-9) == [2], "a rise just short of it does not"


def test_downshift_below_the_line():
    assert drive([8.0, 7.4, 7.3, 7.3], gear=2)[-1] == 1


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_minimum_time_in_gear_counts_from_the_end_of_the_shift(delay):
    """An upshift decided at sample 0 reaches the vehicle at sample d (the delay) and lasts 0.5 s (in
    progress at samples d+1 to d+5); the speed then drops below the downshift line: the downshift
    waits until 1 s after sample d+6, the first that finds the shift over (decided at d+16, on the
    output at 2d+16)."""
    samples = 40
    speeds = [16.0] * 3 + [6.0] * (samples - 3)
    shifting = [False] * (delay + 1) + [True] * 5 + [False] * (samples - delay - 6)
    outputs = drive(speeds, shifting=shifting, delay=delay)
    assert outputs[:delay + 1] == [1] * delay + [2]
    assert outputs.index(1, delay + 1) == 2 * delay + 16, outputs


def test_no_decision_while_a_shift_is_in_progress():
    shifting = [False] + [True] * 30
    assert drive([31.0] * 31, shifting=shifting) == [2] * 31  # the second upshift (above 30 m/s) waits


# steep downshift lines, so that a kick-down can drop two gears: at fuel 0.2 the down lines are
# 8 and 16 m/s, at full fuel 20 and 40 m/s
KICK = ShiftSchedule(fuel_supply=(0.0, 1.0), upshift=((10.0, 30.0), (20.0, 50.0)),
                     downshift=((5.0, 20.0), (10.0, 40.0)), min_time_in_gear=1.0, kick_down_fuel_rise=0.3)


def kick(speed, fuels, fuel0):
    controller = ShiftController(KICK, PERIOD)
    state = controller.initial_state(3, fuel0)
    outputs = []
    for fuel in fuels:
        state = controller.sample(state, speed, fuel, False)
        outputs.append(state.output_gear)
    return outputs


def test_kick_down_drops_gears_at_once():
    """Cruising in 3rd at 17 m/s (above both down lines at fuel 0.2), the throttle floored: below both
    down lines at full fuel, so straight to 1st; at 25 m/s only below the 2-3 line: to 2nd."""
    assert kick(17.0, [0.2, 1.0, 1.0], 0.2) == [3, 1, 1]
    assert kick(25.0, [0.2, 1.0, 1.0], 0.2) == [3, 2, 2]


def test_a_small_fuel_rise_is_no_kick_down():
    """At 23 m/s a rise to 0.4 (0.2 < 0.3) keeps 3rd (the 2-3 down line is at 22 m/s there); the
    same speed floored kicks down; below a down line without a kick: one gear, the normal way."""
    assert kick(23.0, [0.2, 0.4, 0.4], 0.2) == [3, 3, 3]
    assert kick(23.0, [0.2, 1.0, 1.0], 0.2) == [3, 2, 2]
    assert kick(15.0, [0.2, 0.4], 0.2) == [2, 2]  # below the 2-3 line (16) even at fuel 0.2: one gear


def test_a_step_at_time_zero_from_a_steady_start_is_a_kick_down():
    """The controller starts having seen the cruise fuel (`initial_state`); without that
    history the same step is a normal downshift of one gear."""
    assert kick(17.0, [1.0, 1.0], 0.2) == [1, 1]
    assert kick(17.0, [1.0, 1.0], None) == [2, 2]


def test_a_shift_opens_the_lockup_first_and_waits_for_it():
    """Engaged, a wanted shift commands the lock-up open and is held pending (a kick-down too)
    until the first sample at which the engagement is 0."""
    controller = ShiftController(SCHEDULE, PERIOD)
    state = controller.sample(controller.initial_state(1, lockup=1.0), 30.0, 0.5, False, lockup_engagement=1.0)
    assert (state.decided_gear, state.decided_lockup, state.pending_gear) == (1, 0.0, 2)
    state = controller.sample(state, 30.0, 0.5, False, 0.2)
    assert (state.decided_gear, state.output_lockup) == (1, 0.0)
    state = controller.sample(state, 30.0, 0.5, False, 0.0)
    assert (state.decided_gear, state.output_gear, state.pending_gear) == (2, 2, 0), "the shift acts at that sample"


def test_with_a_delay_a_shift_waits_for_every_close_command_in_flight():
    """A close command decided a sample before a wanted shift is still on its way to the Engine
    (delay 2): the shift is held pending until the engagement is 0 after the open command arrived."""
    schedule = replace(SCHEDULE, lockup=LockupSchedule((1,), 12.0, 8.0, 0.5, 0.4))
    controller = ShiftController(schedule, PERIOD, 2)
    state = controller.sample(controller.initial_state(1), 15.0, 1.0, False, 0.0, 0.9)  # below 20 m/s: close
    assert (state.decided_gear, state.decided_lockup, state.output_lockup) == (1, 1.0, 0.0)
    state = controller.sample(state, 15.0, 0.0, False, 0.0, 0.9)  # above 10 m/s at fuel 0: up, open first
    assert (state.decided_gear, state.decided_lockup, state.pending_gear) == (1, 0.0, 2)
    state = controller.sample(state, 15.0, 0.0, False, 0.0, 0.9)  # the close command reaches the output
    assert (state.output_lockup, state.decided_gear) == (1.0, 1), "no shift while a close command is out"
    state = controller.sample(state, 15.0, 0.0, False, 0.2, 0.9)  # the open command reaches it
    assert (state.output_lockup, state.decided_gear) == (0.0, 1)
    state = controller.sample(state, 15.0, 0.0, False, 0.0, 0.9)  # open: the shift is decided
    assert (state.decided_gear, state.output_gear) == (2, 1)
    for _ in range(2):
        state = controller.sample(state, 15.0, 0.0, False, 0.0, 0.9)
    assert state.output_gear == 2, "on the output two samples after its decision"


def test_a_decision_delay_is_whole_samples():
    assert delay_samples(0.0, 0.1) == 0 and delay_samples(0.3, 0.1) == 3
    with pytest.raises(ValueError, match=r"decision_delay = 0.15 s: must be a whole number of sample periods"):
        delay_samples(0.15, 0.1)
    with pytest.raises(ValueError, match="0 or more"):
        delay_samples(-0.1, 0.1)


LOCKUP = LockupSchedule(gears=(3,), close_speed=30.0, open_speed=25.0, close_speed_ratio=0.85,
                        open_speed_ratio=0.8)


def lockup_commands(samples, gear=3):
    """The lock-up command on the output after each (speed, speed ratio) sample, in `gear` (no shifts)."""
    controller = ShiftController(replace(SCHEDULE, upshift=((100.0, 100.0), (100.0, 100.0)),
                                         downshift=((1.0, 1.0), (2.0, 2.0)), lockup=LOCKUP), PERIOD)
    state = controller.initial_state(gear)
    outputs = []
    for speed, ratio in samples:
        state = controller.sample(state, speed, 0.5, False, state.output_lockup, ratio)
        outputs.append(state.output_lockup)
    return outputs


def test_lockup_closes_above_speed_and_ratio_and_opens_below_with_hysteresis():
    """Closes (at its sample) above 30 m/s and 0.85; held between the lines; opens below 25 m/s or 0.8."""
    assert lockup_commands([(29.0, 0.9), (31.0, 0.84), (31.0, 0.9), (31.0, 0.9)]) == [0.0, 0.0, 1.0, 1.0]
    assert lockup_commands([(31.0, 0.9), (27.0, 0.82), (27.0, 1.0), (24.0, 1.0), (24.0, 1.0)]) == [
        1.0, 1.0, 1.0, 0.0, 0.0]
    assert lockup_commands([(31.0, 0.9), (31.0, 0.79), (31.0, 0.79)]) == [1.0, 0.0, 0.0]
    assert lockup_commands([(40.0, 0.95)] * 3, gear=2) == [0.0, 0.0, 0.0], "below lowest_gear it stays open"


def test_schedule_file_round_trip(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(format_shift_schedule(SCHEDULE, "test"))
    loaded = load_shift_schedule(path)
    assert loaded.gear_count == 3
    for pair in (1, 2):
        for fuel in (0.0, 0.3, 1.0):
            assert loaded.upshift_speed(pair, fuel) == pytest.approx(SCHEDULE.upshift_speed(pair, fuel), rel=1e-6)


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("gear_count = 3", "gear_count = 4"), "must hold 3 rows, one per gear pair"),
    (lambda t: t.replace("[18, 36]", "[18, 80]"), "downshift speed 80 km/h must be below the upshift speed 72"),
    (lambda t: t.replace("fuel_supply = [0, 1]", "fuel_supply = [1, 0]"), "fuel_supply[1] = 0: must be in [0, 1]"),
    (lambda t: t.replace("[36, 72]", "[36, -1]"), "upshift_kmh[0][1] = -1: must be > 0 km/h"),
])
def test_bad_schedules_name_file_key_and_rule(tmp_path, edit, message):
    path = tmp_path / "s.toml"
    path.write_text(edit(format_shift_schedule(SCHEDULE, "test")))
    with pytest.raises(DataError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_shift_schedule(path)


def test_the_bundled_schedules_load():
    for name in ("shift_schedule.toml", "four_speed_shift_schedule.toml", "four_speed_comfort_schedule.toml"):
        assert load_shift_schedule(DATA / name).gear_count in (2, 4)
    locked = load_shift_schedule(DATA / "four_speed_comfort_lockup_schedule.toml").lockup
    assert (locked.gears, locked.close_speed * 3.6, locked.open_speed_ratio) == ((4,), pytest.approx(70.0), pytest.approx(0.7))


def test_lockup_table_round_trip_and_checks(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(format_shift_schedule(replace(SCHEDULE, lockup=LOCKUP), "test"))
    assert load_shift_schedule(path).lockup == pytest.approx(LOCKUP)
    path.write_text(path.read_text().replace("open_speed_kmh = 90", "open_speed_kmh = 120"))
    with pytest.raises(DataError, match=r"\[lockup\] open_speed_kmh = 120: must be below close_speed_kmh = 108"):
        load_shift_schedule(path)


def test_shift_map_speeds_are_where_the_d_curves_cross():
    """At each upshift speed the two gears' D_ss are equal (1e-9), gear k above below it, gear k+1 above it."""
    model, _ = build_paper_model(2.4, gear_count=4, gear_ratio_2=1.5, gear_ratio_3=1.0, gear_ratio_4=0.75)
    for pair in (1, 2, 3):
        for fuel in (0.5, 1.0):
            speed = upshift_speed(model, pair, fuel)
            assert speed < gear_speed_limit(model, pair)
            low, high = model.in_gear(pair), model.in_gear(pair + 1)
            d_low, d_high = steady_dynamic_factor(low, fuel, speed), steady_dynamic_factor(high, fuel, speed)
            assert d_low == pytest.approx(d_high, abs=1e-9)
            assert steady_dynamic_factor(low, fuel, 0.97 * speed) > steady_dynamic_factor(high, fuel, 0.97 * speed)
            assert steady_dynamic_factor(low, fuel, 1.03 * speed) < steady_dynamic_factor(high, fuel, 1.03 * speed)
    schedule = shift_map(model, (0.5, 1.0))
    assert schedule.downshift[0][1] == pytest.approx(0.8 * schedule.upshift[0][1])
    assert not schedule.problems()


def test_the_kick_down_rule_can_be_switched_off():
    """With `kick_down = false` the same floored throttle at 17 m/s is a normal downshift of one gear
    (the 2-3 down line at full fuel is 40 m/s), not the drop to 1st."""
    from dataclasses import replace

    controller = ShiftController(replace(KICK, kick_down=False), PERIOD)
    state = controller.initial_state(3, 0.2)
    gears = []
    for fuel in [0.2, 1.0, 1.0]:
        state = controller.sample(state, 17.0, fuel, False)
        gears.append(state.output_gear)
    assert gears == [3, 2, 2]


def test_kick_down_false_is_read_and_written(tmp_path):
    from hdtc_physics.data import format_shift_schedule, load_shift_schedule

    from support import DATA

    text = (DATA / "four_speed_comfort_schedule.toml").read_text().replace("[schedule]", "[schedule]\nkick_down = false")
    (tmp_path / "s.toml").write_text(text)
    schedule = load_shift_schedule(tmp_path / "s.toml")
    assert schedule.kick_down is False
    (tmp_path / "again.toml").write_text(format_shift_schedule(schedule, "test"))
    assert load_shift_schedule(tmp_path / "again.toml").kick_down is False


def test_lockup_gears_as_any_set(tmp_path):
    """`gears = [3, 5]` closes in 3rd and 5th and keeps 4th open (a lower gear or not, hysteresis
    or not); `lowest_gear = 3` is 3rd and above. Exactly one of the two, each gear once and in range."""
    lockup = replace(LOCKUP, gears=(3, 5))
    assert [lockup.command(0.0, gear, 40.0, 0.9) for gear in (2, 3, 4, 5)] == [0.0, 1.0, 0.0, 1.0]
    assert lockup.command(1.0, 4, 27.0, 0.82) == 0.0, "in a gear not listed it opens"
    assert lockup.command(1.0, 5, 27.0, 0.82) == 1.0, "between the lines it holds"
    five = replace(SCHEDULE, upshift=tuple((10.0 * k, 20.0 * k) for k in range(1, 5)),
                   downshift=tuple((5.0 * k, 10.0 * k) for k in range(1, 5)))
    path = tmp_path / "s.toml"
    text = format_shift_schedule(replace(five, lockup=lockup), "test")
    assert "gears = [3, 5]" in text
    path.write_text(text)
    assert load_shift_schedule(path).lockup.gears == (3, 5)
    path.write_text(text.replace("gears = [3, 5]", "lowest_gear = 3"))
    assert load_shift_schedule(path).lockup.gears == (3, 4, 5)
    for bad, message in [("gears = [3, 5]\nlowest_gear = 3", "give one of gears"), ("", "give one of gears"),
                         ("gears = [3, 3]", "names a gear twice"), ("gears = [6]", r"gears\[0\] = 6: must be a whole number from 1 to 5"),
                         ("gears = []", "must be a list of gears")]:
        path.write_text(text.replace("gears = [3, 5]", bad))
        with pytest.raises(DataError, match=message):
            load_shift_schedule(path)
