"""What a sweep keeps of each simulated setup: response metrics as dataset columns, and decimated time series.

Metrics are :func:`replay.engine.response.summary_metrics` of a documented subset of the response
channels, the same numbers ``python -m replay.lap`` writes into its summary: per channel its RMS
(about zero), peak (largest magnitude), and RMS in the body band (0-5 Hz), the mid band (5-10 Hz:
this car's roll mode) and the wheel-hop band (10-30 Hz), all from the record's periodogram so that the bands
add up to the RMS. A column is named
``{channel}_{statistic}``, the channel carrying its unit: ``roll_rad_rms``, ``weight_transfer_n_peak``,
``tyre_load_variation_fl_n_body_band_rms``. The car's rows also carry its aero platform and grip numbers
(:data:`PLATFORM_COLUMNS`, :func:`replay.engine.platform.platform_metrics`, NaN where undefined): aero ride height,
downforce and balance, and per corner the contact-patch load variation over the static load and the time
spent below 10 % of it.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from replay.conventions import CORNERS
from replay.engine.platform import PLATFORM_METRICS, platform_metrics
from replay.engine.response import Response, summary_metrics

METRIC_CHANNELS = (
    "roll_rad",
    "pitch_rad",
    "heave_m",
    "weight_transfer_n",
    *(f"travel_{c}_m" for c in CORNERS),
    *(f"damper_velocity_{c}_mps" for c in CORNERS),
    *(f"tyre_load_{c}_n" for c in CORNERS),
    *(f"tyre_load_variation_{c}_n" for c in CORNERS),
)
"""Body motion (rad, rad, m), total weight transfer dW_1 + dW_2 + dW_long from the tyre loads (N), suspension
travel (m) and damper velocity (m/s), total tyre load and its variation about the lap mean per corner (N)."""
STATISTICS = ("rms", "peak", "body_band_rms", "mid_band_rms", "wheel_hop_band_rms")


def metric_columns(channels) -> tuple[str, ...]:
    """Every statistic of every channel, ``{channel}_{statistic}``, channel by channel."""
    return tuple(f"{channel}_{statistic}" for channel in channels for statistic in STATISTICS)


METRIC_COLUMNS = metric_columns(METRIC_CHANNELS)
TIMESERIES_CHANNELS = ("roll_rad", "pitch_rad", "heave_m", "weight_transfer_n") + tuple(
    f"{quantity}_{c}_{unit}" for quantity, unit in (("travel", "m"), ("tyre_load", "n")) for c in CORNERS
)
"""Channels of the decimated time series (the variation is the load less its mean: not stored twice)."""


PLATFORM_COLUMNS = PLATFORM_METRICS
"""The car's platform and grip columns, after :data:`METRIC_COLUMNS`."""


def metrics(response: Response, channels=METRIC_CHANNELS, *, platform: bool = False) -> dict[str, float]:
    """Every statistic of every one of ``channels`` (default: the car's, :data:`METRIC_COLUMNS`) of one response
    (a :class:`replay.engine.response.Response` or anything with ``time_s`` and ``channels()``, such as a quarter
    car's); ``platform``: then the car's :data:`PLATFORM_COLUMNS` too (an undefined one NaN)."""
    summary = summary_metrics(response, channels)
    out = {f"{c}_{s}": summary[c][s] for c in channels for s in STATISTICS}
    if platform:
        out.update({name: np.nan if v is None else v for name, v in platform_metrics(response).items()})
    return out


def decimated(response: Response, factor: int, names=TIMESERIES_CHANNELS) -> dict[str, np.ndarray]:
    """``time_s`` and the channels ``names`` (default: the car's :data:`TIMESERIES_CHANNELS`) at every
    ``factor``-th step, low-passed first (zero-phase FIR, scipy.signal.decimate) so that nothing above the new
    Nyquist frequency aliases into them."""
    channels = response.channels()
    out = {"time_s": channels["time_s"][::factor]}
    for name in names:
        values = channels[name]
        out[name] = signal.decimate(values, factor, ftype="fir", zero_phase=True) if factor > 1 else values
    return out
