"""Shift speeds as design variables of an optimisation: `upshift_kmh_<pair>` is gear pair <pair>'s
upshift speed at full fuel (the schedule's lines scaled to it, `optimize.scaled_schedule_text`)."""
import re
from typing import Optional

SHIFT_VARIABLE = re.compile(r"^upshift_kmh_(?P<pair>[1-9])$")


def shift_pair(variable: str) -> Optional[int]:
    """The gear pair (1 for 1-2) of a shift-speed variable `upshift_kmh_<pair>`; None for others."""
    match = SHIFT_VARIABLE.match(variable)
    return int(match["pair"]) if match else None
