"""The training and prediction figures a race engineer reads: every axis says what it is and in which unit."""

from __future__ import annotations

import numpy as np
import pytest

from learn import report
from learn.curves import CURVES
from learn.features import TABLE_NAMES
from learn.inverse import SetupMap
from learn.models import INDYCAR
from learn.space import NAMES, load_space


@pytest.fixture
def figures(monkeypatch):
    """The figures the report functions would save, kept open instead."""
    kept = []
    monkeypatch.setattr(report, "_save", lambda fig, path: kept.append(fig))
    yield kept
    for fig in kept:
        report.plt.close(fig)


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("cog_height_m", ("cog height", "m")),
        ("roll_stiffness_front_nm_per_deg", ("roll stiffness front", "N m/deg")),
        ("spring_rate_rear_n_per_m", ("spring rate rear", "N/m")),
        ("damper_low_speed_slope_front_ns_per_m", ("damper low speed slope front", "N s/m")),
        ("damper_knee_velocity_rear_mps", ("damper knee velocity rear", "m/s")),
        ("roll_centre_slope_front_m_per_m", ("roll centre slope front", "m/m")),
        ("damper_rebound_ratio_front", ("damper rebound ratio front", "-")),
        ("front.damper_force_n_vs_velocity_mps@0.1", ("damper force", "N")),
    ],
)
def test_a_name_says_its_quantity_and_unit(name, expected):
    assert report.quantity(name) == expected


def test_every_output_and_table_entry_has_a_unit_but_the_ratios():
    unitless = [n for n in (*NAMES, *TABLE_NAMES) if report.quantity(n)[1] == "-"]
    assert unitless == ["damper_rebound_ratio_front", "damper_rebound_ratio_rear"]


def test_outputs_png_labels_target_and_predicted_in_the_outputs_unit(figures):
    outputs = ("cog_height_m", "roll_stiffness_front_nm_per_deg", "damper_rebound_ratio_front")
    model = SetupMap.build(("a", "b"), outputs, hidden=(4,), activation="silu", log_inputs=True)
    x, y = np.exp(np.random.default_rng(0).normal(size=(10, 2))), np.random.default_rng(1).normal(size=(10, 3))
    model.fit_normalisation(x, y)
    report.outputs_png("outputs.png", model, x, y)
    [fig] = figures
    axes = [ax for ax in fig.axes if ax.axison]
    assert [(ax.get_xlabel(), ax.get_ylabel()) for ax in axes] == [
        ("target [m]", "predicted [m]"),
        ("target [N m/deg]", "predicted [N m/deg]"),
        ("target [-]", "predicted [-]"),
    ]


def test_curves_png_labels_both_axes_with_units(figures):
    space = load_space()
    report.curves_png("curves.png", {"baseline": space.baseline}, INDYCAR)
    [fig] = figures
    labels = {ax.get_title(): (ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes}
    assert set(labels) == set(CURVES)
    assert labels["front.damper_force_n_vs_velocity_mps"] == ("velocity [m/s]", "damper force [N]")
    assert labels["rear.spring_force_n_vs_compression_m"] == ("compression [m]", "spring force [N]")
    assert labels["front.roll_centre_height_m_vs_ride_height_change_m"] == (
        "ride height change [m]",
        "roll centre height [m]",
    )
