"""The quarter car's setup sheet: one corner (the keys of a full car's axle less roll stiffness and roll centre)
and the inerter between body and wheel; ``replay/quarter_car/setups/quarter_car.toml`` is the paper's."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import tomli_w

from replay.files import write_atomically
from replay.sheets.corner_setup import CornerSetup, corner_fields
from replay.sheets.sheet import check_keys, check_model, name_and_description, read_sheet, sheet_number

QUARTER_CAR_BASELINE = Path(__file__).resolve().parent / "setups" / "quarter_car.toml"


@dataclasses.dataclass(frozen=True)
class QuarterCarSetup:
    """A quarter car's setup sheet: one corner (``[corner]``, the keys of an axle less roll stiffness and roll
    centre) and the inerter between body and wheel, kg (0: none)."""

    name: str
    description: str
    inerter_kg: float
    corner: CornerSetup

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "description": self.description,
            "inerter_kg": self.inerter_kg,
            "corner": self.corner.to_dict(),
        }

    def write(self, path: Path) -> None:
        """Write the sheet as TOML (temporary name, then rename: never half-written)."""
        write_atomically(Path(path), tomli_w.dumps(self.to_dict()))


def quarter_car_setup_from_dict(data: dict, *, source: str = "setup") -> QuarterCarSetup:
    """A validated :class:`QuarterCarSetup` from parsed TOML."""
    check_model(source, data, "quarter car")
    check_keys(source, "", data, ["name", "inerter_kg", "corner"], ("description",))
    name, description = name_and_description(source, data)
    return QuarterCarSetup(
        name=name,
        description=description,
        inerter_kg=sheet_number(source, "inerter_kg", data["inerter_kg"]),
        corner=CornerSetup(**corner_fields(source, "corner", data["corner"])),
    )


def load_quarter_car_setup(path: Path = QUARTER_CAR_BASELINE) -> QuarterCarSetup:
    """Read and validate a quarter car's setup sheet (TOML)."""
    path = Path(path)
    return quarter_car_setup_from_dict(read_sheet(path, QUARTER_CAR_BASELINE.parent), source=str(path))
