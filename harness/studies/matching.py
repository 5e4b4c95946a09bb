"""Harmonising engine and converter: the reducer ratio of eq. (56) and the matching chart.

The paper chooses the reducer ratio i_r so that the stall point (vehicle held, i = 0) falls at a
target engine speed, 0.75–0.85 of the max-power speed for diesel engines. The matching chart is
the classic one: the engine's full-load torque referred to the pump shaft, M_r(ω_p) =
φ M_full(i_r ω_p) i_r η_r, against the pump's load parabolas M_p = λ(i) ρ D⁵ n_p² for several
speed ratios; where they cross the engine and converter run together at that speed ratio.
"""
from dataclasses import dataclass
from typing import List, Sequence

from hdtc_physics.assembly import make_powertrain
from hdtc_physics.data import PowertrainData
from hdtc_physics.equilibrium import (
    NoEquilibriumError,
    max_power_point,
    max_torque_point,
    pump_equilibrium_speed,
    reducer_ratio_for_stall_speed,
    zero_torque_speed,
)
from hdtc_physics.units import rad_s_to_rpm

from ..core.errors import ArgumentError


CHART_SPEED_RATIOS = (0.0, 0.5, 0.8, 0.9, 0.95, 0.98)
CHART_FUEL_SUPPLIES = (1.0, 0.75, 0.5)


@dataclass(frozen=True)
class MatchPoint:
    fraction: float             # of the max-power speed
    reducer_ratio: float        # i_r by eq. (56)
    stall_engine_speed: float   # rad/s, with that i_r
    stall_engine_torque: float  # N·m
    stall_turbine_torque: float  # N·m


def match(data: PowertrainData, fractions: Sequence[float], fuel_supply: float = 1.0) -> List[MatchPoint]:
    """For each target stall speed (a fraction of the max-power speed): i_r by eq. (56), and the
    stall point the model then gives (which must land on the target). A fraction where the engine
    gives no torque is an ArgumentError naming it."""
    import dataclasses

    powertrain = make_powertrain(data)
    side = powertrain.engine_side
    full_load = side.engine.full_load
    top = max_power_point(full_load).speed
    points = []
    for index, fraction in enumerate(fractions):
        try:
            ratio = reducer_ratio_for_stall_speed(full_load, side.converter, side.reducer.efficiency,
                                                  fraction * top, fuel_supply)
        except NoEquilibriumError as error:
            raise ArgumentError(f"fractions[{index}] = {fraction:g}: {error} ({fraction:g} x the max-power speed, "
                                f"{rad_s_to_rpm(fraction * top):.0f} rpm, of {data.path})") from None
        parameters = data.parameters.replaced({"reducer_ratio": ratio}, "hdtc match")
        matched = make_powertrain(dataclasses.replace(data, parameters=parameters)).engine_side
        pump_speed = pump_equilibrium_speed(matched, 0.0, fuel_supply)
        engine_speed = matched.reducer.engine_speed(pump_speed)
        points.append(MatchPoint(fraction, ratio, engine_speed, matched.engine.torque(engine_speed, fuel_supply),
                                 matched.converter.torques(pump_speed, 0.0)[1]))
    return points


def match_report(data: PowertrainData, points: List[MatchPoint], fuel_supply: float) -> str:
    from ..core.tables import text_table

    powertrain = make_powertrain(data)
    side = powertrain.engine_side
    full_load = side.engine.full_load
    top, peak = max_power_point(full_load), max_torque_point(full_load)
    stall = pump_equilibrium_speed(side, 0.0, fuel_supply)
    lines = [
        f"engine: max torque {peak.torque:.1f} N.m at {rad_s_to_rpm(peak.speed):.0f} rpm, max power "
        f"{top.power / 1e3:.1f} kW at {rad_s_to_rpm(top.speed):.0f} rpm, zero torque at "
        f"{rad_s_to_rpm(zero_torque_speed(full_load)):.0f} rpm; fuel supply {fuel_supply:g}",
        f"data set: i_r = {side.reducer.ratio:g} stalls the engine at {rad_s_to_rpm(side.reducer.engine_speed(stall)):.0f} rpm "
        f"({side.reducer.engine_speed(stall) / top.speed:.2f} of the max-power speed)",
        "",
        text_table(["target (of max-power speed)", "i_r (eq. 56)", "stall engine speed [rpm]", "engine torque [N.m]",
                    "turbine torque at stall [N.m]"],
                   [[f"{p.fraction:.2f}", f"{p.reducer_ratio:.4f}", f"{rad_s_to_rpm(p.stall_engine_speed):.0f}",
                     f"{p.stall_engine_torque:.1f}", f"{p.stall_turbine_torque:.1f}"] for p in points]),
    ]
    return "\n".join(lines)


def coinciding_loads(converter, pump_speeds, ratios, tolerance: float = 0.01):
    """[(speed ratios, pump load curve)]: ratios whose load parabolas differ by less than
    `tolerance` (relative, at the largest load) share one curve and one legend entry."""
    groups = []
    for i in ratios:
        load = [converter.torques(w, i * w)[0] for w in pump_speeds]
        for group, first in groups:
            if max(abs(a - b) for a, b in zip(load, first)) <= tolerance * max(abs(v) for v in first):
                group.append(i)
                break
        else:
            groups.append(([i], load))
    return groups


def matching_chart(data: PowertrainData, path, ratios=CHART_SPEED_RATIOS, fuels=CHART_FUEL_SUPPLIES):
    """The engine–converter matching chart as a PNG (torques at the pump shaft against pump speed)."""
    import numpy as np

    from ..results.plots import new_figure, save_figure

    side = make_powertrain(data).engine_side
    reducer, converter = side.reducer, side.converter
    top = max_power_point(side.engine.full_load).speed
    pump_speeds = np.linspace(0.0, 1.15 * top / reducer.ratio, 400)
    figure, axis = new_figure(size=(8, 5.5))
    for fuel in fuels:
        torque = [reducer.pump_side_torque(side.engine.torque(reducer.engine_speed(w), fuel), reducer.engine_speed(w))
                  for w in pump_speeds]
        axis.plot(rad_s_to_rpm(pump_speeds), torque, linewidth=2, label=f"engine at the pump, fuel {fuel:g}")
    for group, load in coinciding_loads(converter, pump_speeds, ratios):
        names = ", ".join(f"{i:g}" for i in group)
        note = " (coincide: λ_p nearly constant)" if len(group) > 1 else ""
        axis.plot(rad_s_to_rpm(pump_speeds), load, "--", linewidth=1.3, label=f"pump load, i = {names}{note}")
    stall = pump_equilibrium_speed(side, 0.0, 1.0)
    axis.plot([rad_s_to_rpm(stall)], [converter.torques(stall, 0.0)[0]], "ko",
              label=f"stall point, i_r = {reducer.ratio:g}")
    limit = 1.3 * max(reducer.pump_side_torque(side.engine.torque(reducer.engine_speed(w), 1.0), 1.0)
                      for w in pump_speeds)
    axis.set_ylim(0.0, limit)
    axis.set_xlabel("pump speed [rpm]")
    axis.set_ylabel("torque at the pump shaft [N·m]")
    axis.set_title("Engine–converter matching: engine torque at the pump against the pump's load M_p = λ(i) ρ D⁵ n_p²",
                   fontsize=10)
    axis.grid(True, alpha=0.3)
    axis.legend(loc="upper left", fontsize=8)
    return save_figure(figure, path)


def match_json(data: PowertrainData, points: List[MatchPoint], fuel_supply: float) -> dict:
    """The matched reducer ratios (SI), and the data set's own stall point."""
    side = make_powertrain(data).engine_side
    stall = pump_equilibrium_speed(side, 0.0, fuel_supply)
    top = max_power_point(side.engine.full_load)
    return {
        "data": str(data.path), "fuel_supply": fuel_supply,
        "max_power_speed": top.speed, "max_power": top.power,
        "reducer_ratio": side.reducer.ratio, "stall_engine_speed": side.reducer.engine_speed(stall),
        "matched": [{"fraction": p.fraction, "reducer_ratio": p.reducer_ratio,
                     "stall_engine_speed": p.stall_engine_speed, "stall_engine_torque": p.stall_engine_torque,
                     "stall_turbine_torque": p.stall_turbine_torque} for p in points],
    }
