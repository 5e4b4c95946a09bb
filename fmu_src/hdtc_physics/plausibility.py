"""How far a car's data lie from what real cars have (docs/model.md, "Making your own car"): the
figures behind the warnings of `hdtc check` and `hdtc run`. The paper's data set is one such car
(its turbine inertia of 0.9 kg·m² and its stall far below the engine's torque peak are the paper's
own); a car built from it by changing a few values keeps them, and a multi-speed gearset then
shows what they do: inertia phases of several seconds with hundreds of kJ of clutch heat.

Each check gives its number and the limit beyond which no production car lies:
* the turbine's share of the car's kinetic energy in the top gear, ½ J_t ω_T² over ½ m v², which
  is J_t c² / m with c = ω_T / v (it does not depend on the speed): well below 1 % in real cars
  (J_t 0.03–0.1 kg·m² behind an overall ratio of 8–12 /m), warned above TURBINE_ENERGY_LIMIT;
* the stall speed (vehicle held, full fuel) as a fraction of the engine speed of its largest
  torque: 0.5–1 in real matchings (the paper's own matching study puts it at 0.75–0.85 of the
  max-power speed), warned below STALL_FRACTION_LIMIT;
* the longest inertia phase of a run's shifts: 0.2–1 s in real automatic transmissions, warned
  above SHIFT_DURATION_LIMIT.
"""
from typing import NamedTuple, Optional, Sequence

from .equilibrium import max_torque_point, stall_pump_speed
from .powertrain import Powertrain

TURBINE_ENERGY_LIMIT = 0.05   # share of the car's kinetic energy in the turbine, top gear
STALL_FRACTION_LIMIT = 0.5    # stall engine speed / engine speed of the largest torque
SHIFT_DURATION_LIMIT = 2.0    # s: the longest inertia phase of a shift


class Figure(NamedTuple):
    value: float
    limit: float


def turbine_energy_share(model: Powertrain) -> Figure:
    """J_t c² / m in the top gear: the turbine's kinetic energy over the car's at any speed."""
    gears = len(model.transmission.gears) if model.transmission is not None else 1
    top = model.in_gear(gears).vehicle_side
    ratio = top.driveline.turbine_speed(1.0)  # ω_T per m/s of vehicle speed
    return Figure(top.driveline.turbine_inertia * ratio * ratio / top.mass, TURBINE_ENERGY_LIMIT)


def stall_fraction(model: Powertrain) -> Figure:
    """The engine speed at stall (full fuel, turbine held) over the engine speed of its largest torque."""
    side = model.engine_side
    stall = side.reducer.engine_speed(stall_pump_speed(side, 1.0))
    return Figure(stall / max_torque_point(side.engine.full_load).speed, STALL_FRACTION_LIMIT)


def longest_shift(shifts: Sequence[dict]) -> Optional[dict]:
    """The shift with the longest inertia phase, or None without shifts."""
    timed = [s for s in shifts if s.get("duration")]
    return max(timed, key=lambda s: s["duration"]) if timed else None
