"""Units and descriptions of a run's series columns, for series_columns.csv and metrics.json."""
from hdtc_physics.outputs import QUANTITIES


def column_info(name: str) -> dict:
    """Unit and description of a series column (also the extra FMU outputs a scenario records)."""
    from hdtc_fmi.variables import FMU_VARIABLES

    quantity = QUANTITIES.get(name)
    if quantity is not None:
        return {"unit": quantity.unit, "description": quantity.description}
    for table in FMU_VARIABLES.values():
        for variable in table:
            if variable.name == name:
                return {"unit": variable.unit, "description": variable.description}
    return {"unit": "", "description": ""}
