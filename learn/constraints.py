"""What a setup must not do on the drive for a search to return it: the car's limits as constraints.

A setup the optimiser returns is advice only if the car could run it. Every search (CMA-ES in
:mod:`learn.optimize`, NSGA-II in :mod:`learn.pareto`, the closed loop of :mod:`learn.predict`) judges each
candidate it simulates by three limits, from the sweep's own platform columns
(:func:`replay.engine.platform.platform_metrics`):

- ``floor``: the deepest floor strike on either axle, at most ``--max-strike-mm`` (default: what the skid takes,
  :attr:`replay.engine.forces.SkidPlank.strike_allowance_m`);
- ``floor_contact``: the time either axle's floor spends on the road, at most ``--max-floor-contact`` of the run
  (default 1 %: a strike over a bump or a kerb, not a floor that drags along the lap);
- ``airborne``: the time any one wheel spends in the air, at most ``--max-airborne`` of the run (default: what a
  credible replay allows, :data:`replay.fit.credibility.MAX_AIRBORNE_SHARE`: a race car leaves the road over kerbs
  and crests, for a fraction of a second at a time, not for a large part of the lap);
- ``stops``: how far any corner runs into its bump stop, or a heave element into its packer, at most
  ``--max-stop-mm`` beyond first contact (default 10 mm, half the baseline's 20 mm of bump rubber: a car on
  the stops is a car on a spring twenty times its own).

Each limit's margin is ``1 - value / limit``: 0 at the limit, > 0 inside it. A search treats a negative margin as
a constraint (pymoo's inequality constraints; a penalty in CMA-ES, whose best is the best of the feasible ones),
not as a filter applied afterwards, and reports every returned setup's margins.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from replay.conventions import AXLES, CORNERS
from replay.engine.forces import SkidPlank
from replay.fit.credibility import MAX_AIRBORNE_SHARE

NAMES = ("floor", "floor_contact", "airborne", "stops")


@dataclasses.dataclass(frozen=True)
class Constraints:
    """The limits of a search (see the module doc), in SI."""

    strike_depth_m: float = SkidPlank.strike_allowance_m
    floor_contact_share: float = 0.01
    airborne_share: float = MAX_AIRBORNE_SHARE
    stop_travel_m: float = 0.010

    def values(self, metrics: np.ndarray, columns, duration_s: float) -> np.ndarray:
        """(n, len(NAMES)) each limit's quantity for metric rows (n, len(columns)), in :data:`NAMES` order."""

        def worst(names) -> np.ndarray:
            return np.max(metrics[:, [columns.index(name) for name in names]], axis=1)

        return np.column_stack(
            [
                worst([f"floor_strike_depth_m_{axle}" for axle in AXLES]),
                worst([f"floor_strike_s_{axle}" for axle in AXLES]) / duration_s,
                worst([f"tyre_{c}_airborne_s" for c in CORNERS]) / duration_s,
                worst(
                    [*(f"bump_stop_travel_{c}_m_max" for c in CORNERS), *(f"packer_travel_{a}_m_max" for a in AXLES)]
                ),
            ]
        )

    @property
    def limits(self) -> np.ndarray:
        return np.array([self.strike_depth_m, self.floor_contact_share, self.airborne_share, self.stop_travel_m])

    def margins(self, metrics: np.ndarray, columns, duration_s: float) -> np.ndarray:
        """(n, len(NAMES)) ``1 - value / limit`` per limit (NaN where the setup did not run)."""
        return 1.0 - self.values(metrics, columns, duration_s) / self.limits

    def record(self) -> dict:
        return {
            "floor_strike_depth_m": self.strike_depth_m,
            "floor_contact_share": self.floor_contact_share,
            "airborne_share": self.airborne_share,
            "stop_travel_m": self.stop_travel_m,
        }


def margins_record(margins: np.ndarray) -> dict[str, float]:
    """One setup's margins by name."""
    return {name: float(m) for name, m in zip(NAMES, margins, strict=True)}


def margins_text(margins: dict[str, float]) -> str:
    """``floor +0.32, airborne -0.10 (violated), ...``: one setup's margins in a line."""
    return ", ".join(f"{name} {m:+.2f}{' (violated)' if m < 0 else ''}" for name, m in margins.items())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The limits as flags of a search command."""
    default = Constraints()
    parser.add_argument(
        "--max-strike-mm",
        type=float,
        default=default.strike_depth_m * 1e3,
        help="deepest floor strike a returned setup may have, mm "
        f"(default {default.strike_depth_m * 1e3:g}: what the skid takes)",
    )
    parser.add_argument(
        "--max-floor-contact",
        type=float,
        default=default.floor_contact_share,
        help="largest share of the run either axle's floor may spend on the road "
        f"(default {default.floor_contact_share:g})",
    )
    parser.add_argument(
        "--max-airborne",
        type=float,
        default=default.airborne_share,
        help=f"largest share of the run any wheel may spend in the air (default {default.airborne_share:g})",
    )
    parser.add_argument(
        "--max-stop-mm",
        type=float,
        default=default.stop_travel_m * 1e3,
        help=f"furthest any corner may run into its bump stop or packer, mm (default {default.stop_travel_m * 1e3:g})",
    )


def from_arguments(args: argparse.Namespace, error: type) -> Constraints:
    """The limits the flags set; ``error`` names a flag that is not a positive number."""
    for flag, value in (
        ("--max-strike-mm", args.max_strike_mm),
        ("--max-floor-contact", args.max_floor_contact),
        ("--max-airborne", args.max_airborne),
        ("--max-stop-mm", args.max_stop_mm),
    ):
        if not (np.isfinite(value) and value > 0):
            raise error(f"{flag}: expected a positive number, got {value:g}")
    return Constraints(args.max_strike_mm / 1e3, args.max_floor_contact, args.max_airborne, args.max_stop_mm / 1e3)
