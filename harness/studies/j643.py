"""`hdtc j643`: a λ-form converter characteristic written as SAE J643 test data.

Everything is checked before anything is written, and the new file replaces an existing one
only after it has been written beside it and loaded back as a valid converter file.
"""
from pathlib import Path

from hdtc_physics.data import DataError, format_j643_file, load_converter_characteristic

from ..core.errors import ArgumentError, InputError, OutputError
from ..core.files import atomic_write


def write_j643(converter: Path, out: Path, *, diameter: float, density: float, unit: str,
               speed_ratio_step: float) -> int:
    """Write `out`; returns the number of rows. The arguments are checked by the API (`hdtc.j643`)."""
    if out.is_dir():
        raise OutputError(f"--out {out}: is a folder; give the name of the file to write")
    characteristic, _ = load_converter_characteristic(converter)
    count = int(characteristic.valid_speed_ratio / speed_ratio_step + 1e-9)
    if count < 1:
        raise ArgumentError(f"speed_ratio_step = {speed_ratio_step:g}: larger than the data's range of speed ratios "
                            f"(0 to {characteristic.valid_speed_ratio:g}); at least two rows are needed")
    ratios = [round(k * speed_ratio_step, 12) for k in range(count + 1)]
    source = (f"generated from {converter.name} by `hdtc j643` "
              f"(D = {diameter:g} m, rho = {density:g} kg/m3)")
    text = format_j643_file(characteristic, ratios, unit=unit, test_diameter=diameter,
                            test_fluid_density=density, source=source)
    try:  # what is written must load
        atomic_write(out, text.encode(), check=load_converter_characteristic)
    except DataError as error:
        raise InputError(f"the J643 data for these arguments would not load ({error}); {out} is unchanged") from None
    return len(ratios)
