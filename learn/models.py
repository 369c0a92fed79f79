"""The vehicle models the learning side sweeps, and what it measures, learns and optimises of each.

A :class:`VehicleModel` names the rig that simulates it, the response channels a sweep keeps, the
feature modes the inverse map can read, the optimiser's objectives, and the code files whose content
decides a sweep's numbers. Two are defined, run by the same sweep, training, optimisation and
prediction code:

- :data:`INDYCAR`: the 7-DOF car on the seven-post rig (:class:`replay.full_car.rig.Rig`). Features ``paper``
  (the paper's four inputs: RMS of roll, pitch, heave and total weight transfer) and ``rich`` (RMS, peak
  and the three band RMS of those, the four travels, damper velocities and tyre-load variations; 80
  numbers).
- :data:`QUARTER_CAR`: the paper's quarter car on one post (:class:`replay.quarter_car.rig.QuarterCarRig`).
  Features ``paper`` (its two outputs: RMS suspension travel and tyre deflection) and ``rich`` (every
  statistic of travel, tyre deflection, body acceleration and tyre-load variation; 20 numbers).

Every objective is the mean over its metrics of metric / baseline metric (:mod:`learn.optimize`).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import numpy as np

from learn import metrics
from learn.curves import car_setup_curves, quarter_car_road_gains, quarter_car_setup_curves
from replay.conventions import CORNERS
from replay.engine.rig import PostRig
from replay.full_car.car import Car
from replay.full_car.rig import Rig
from replay.full_car.setup import load_setup
from replay.quarter_car.rig import QuarterCarRig
from replay.quarter_car.setup import load_quarter_car_setup


@dataclasses.dataclass(frozen=True)
class VehicleModel:
    """One model of the framework, as the learning side sees it.

    Attributes:
        name: what ``--model`` and a sweep's manifest call it.
        called: how a sentence names it, article included ("an IndyCar").
        rig: builds the :class:`replay.engine.rig.PostRig` that simulates a list of its setups (:func:`on_car` binds the
            IndyCar's to a car of its own).
        compiled_callback: compiles its rig's callback in this process (a sweep's workers do, before their work).
        load_sheet: reads one of its setup sheets (TOML).
        metric_channels: the response channels a sweep summarises (:func:`learn.metrics.metrics`).
        platform: whether its rows also carry the aero platform and grip columns
            (:data:`learn.metrics.PLATFORM_COLUMNS`).
        timeseries_channels: the channels of a sweep's decimated time series.
        feature_modes: mode -> metric columns the inverse map reads.
        objectives: name -> metric columns the optimiser averages (relative to the baseline).
        default_objective: the objective ``python -m learn.optimize`` minimises unless told.
        exclusion_parameters: where ``python -m learn.train --exclude`` measures a setup's neighbourhood.
        default_input: the built-in drive of a sweep (:data:`replay.road.inputs.INPUTS`).
        curve_table: whether its setups have the paper's table of curves (:func:`learn.features.table_vector`).
        plot_channels: channel -> (label, plotted unit, factor from SI) of a comparison report's figures.
        paper_result: what the paper found for this model, quoted beside a prediction's report.
        setup_curves: a setup's varied curves, name -> (grid, values): what a report draws.
        road_gains: a setup's closed-form gains per unit road (frequencies, output -> complex gain), drawn by a
            report beside the curves; None where the model has no closed form.
    """

    name: str
    called: str
    rig: Callable[..., PostRig]
    compiled_callback: Callable[[], tuple]
    load_sheet: Callable
    metric_channels: tuple[str, ...]
    timeseries_channels: tuple[str, ...]
    feature_modes: dict[str, tuple[str, ...]]
    objectives: dict[str, tuple[str, ...]]
    default_objective: str
    exclusion_parameters: tuple[str, ...]
    default_input: str
    curve_table: bool
    plot_channels: dict[str, tuple[str, str, float]]
    paper_result: str
    setup_curves: Callable[..., dict[str, tuple[np.ndarray, np.ndarray]]]
    road_gains: Callable[..., tuple[np.ndarray, dict[str, np.ndarray]]] | None = None
    platform: bool = False

    @property
    def metric_columns(self) -> tuple[str, ...]:
        return metrics.metric_columns(self.metric_channels) + (metrics.PLATFORM_COLUMNS if self.platform else ())

    def metrics(self, response) -> dict[str, float]:
        return metrics.metrics(response, self.metric_channels, platform=self.platform)

    def decimated(self, response, factor: int):
        return metrics.decimated(response, factor, self.timeseries_channels)


PAPER_FEATURES = ("roll_rad_rms", "pitch_rad_rms", "heave_m_rms", "weight_transfer_n_rms")
RICH_CHANNELS = (
    "roll_rad",
    "pitch_rad",
    "heave_m",
    "weight_transfer_n",
    *(f"travel_{c}_m" for c in CORNERS),
    *(f"damper_velocity_{c}_mps" for c in CORNERS),
    *(f"tyre_load_variation_{c}_n" for c in CORNERS),
)
RICH_FEATURES = metrics.metric_columns(RICH_CHANNELS)
TYRE_LOAD = tuple(f"tyre_load_variation_{c}_n_rms" for c in CORNERS)

INDYCAR = VehicleModel(
    name="indycar",
    called="an IndyCar",
    rig=Rig,
    compiled_callback=Rig.compiled_callback,
    load_sheet=load_setup,
    metric_channels=metrics.METRIC_CHANNELS,
    timeseries_channels=metrics.TIMESERIES_CHANNELS,
    feature_modes={"paper": PAPER_FEATURES, "rich": RICH_FEATURES},
    objectives={"paper": PAPER_FEATURES, "tyre-load": TYRE_LOAD, "combined": PAPER_FEATURES + TYRE_LOAD},
    default_objective="combined",
    exclusion_parameters=(
        "static_ride_height_front_m",
        "static_ride_height_rear_m",
        "roll_stiffness_front_nm_per_deg",
        "roll_stiffness_rear_nm_per_deg",
    ),
    default_input="default-lap",
    curve_table=True,
    plot_channels={
        "roll_rad": ("roll", "deg", np.degrees(1.0)),
        "pitch_rad": ("pitch", "deg", np.degrees(1.0)),
        "heave_m": ("heave", "mm", 1e3),
        "weight_transfer_n": ("weight transfer", "N", 1.0),
    },
    paper_result=(
        "The paper's Table 5: baseline h = 0.30 m, k_phi1 = 3297.5, k_phi2 = 2270.5 N m/deg; optimised 0.2727 m, "
        "2997.7, 2064.1; its ANN h = 0.2757 m (1.1 % off)."
    ),
    setup_curves=car_setup_curves,
    platform=True,
)

QUARTER_CAR_CHANNELS = ("travel_m", "tyre_deflection_m", "body_accel_mps2", "tyre_load_variation_n")
"""Suspension travel (m), tyre deflection (m), sprung-mass acceleration (m/s^2), tyre-load variation (N)."""
QUARTER_CAR_PAPER_FEATURES = ("travel_m_rms", "tyre_deflection_m_rms")
QUARTER_CAR = VehicleModel(
    name="quarter-car",
    called="a quarter car",
    rig=QuarterCarRig,
    compiled_callback=QuarterCarRig.compiled_callback,
    load_sheet=load_quarter_car_setup,
    metric_channels=QUARTER_CAR_CHANNELS,
    timeseries_channels=("road_m", "travel_m", "tyre_deflection_m", "body_accel_mps2"),
    feature_modes={"paper": QUARTER_CAR_PAPER_FEATURES, "rich": metrics.metric_columns(QUARTER_CAR_CHANNELS)},
    objectives={
        "paper": QUARTER_CAR_PAPER_FEATURES,
        "comfort-grip": ("body_accel_mps2_rms", "tyre_load_variation_n_rms"),
        "combined": tuple(f"{c}_rms" for c in QUARTER_CAR_CHANNELS),
    },
    default_objective="paper",
    exclusion_parameters=("spring_rate_n_per_m", "damper_rate_ns_per_m"),
    default_input="swept-sine",
    curve_table=False,
    plot_channels={
        "travel_m": ("suspension travel", "mm", 1e3),
        "tyre_deflection_m": ("tyre deflection", "mm", 1e3),
        "body_accel_mps2": ("body acceleration", "m/s^2", 1.0),
    },
    paper_result=(
        "The paper's Table 4: baseline k = 210,412.92 N/m, c = 3503 N s/m; optimised 294,580 N/m, 4904 N s/m "
        "(+40 % each); its ANN 294,580 N/m, 4903.8 N s/m (R = 0.99)."
    ),
    setup_curves=quarter_car_setup_curves,
    road_gains=quarter_car_road_gains,
)

MODELS = {model.name: model for model in (INDYCAR, QUARTER_CAR)}


def on_car(car: Car) -> VehicleModel:
    """The IndyCar model with ``car``'s fixed data (a vehicle sheet, :mod:`replay.full_car.car`) instead of the
    default."""
    return dataclasses.replace(INDYCAR, rig=functools.partial(Rig, car=car))
