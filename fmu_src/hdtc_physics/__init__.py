"""Pure physics of the ICE + hydrodynamic torque converter + vehicle model (no FMI imports).

Modules, from the bottom up: `units`, `curves`, `numerics`; the components `engine`,
`converter`, `driveline`, `road`; the two model sides and their coupling in `powertrain`;
`stepping` (sub-stepped integration as the FMUs use it), `equilibrium` (stall, steady state,
eq. 56); `parameters` and `data` (validated TOML data files), `assembly` (building the model
from parameters); `run`, `reference` (scipy monolithic solve) and `metrics`.
Only `reference` and `metrics` need numpy/scipy; everything the FMUs import is standard library.
"""
