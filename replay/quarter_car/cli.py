"""``python -m replay.quarter_car``: replay the quarter car over a road input, and check its simulated frequency
response against the closed form (:mod:`replay.quarter_car.linear`, :mod:`replay.quarter_car.frf`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from replay.cli import OUT_WRITTEN_INTO, Parser, command, folder_path
from replay.engine.rig import RIG_BANDWIDTH_HZ
from replay.engine.runner import DivergedError
from replay.files import output_folder
from replay.quarter_car.frf import frequency_response
from replay.quarter_car.linear import LinearQuarterCar, resonances
from replay.quarter_car.plots import frequency_response_png, time_png
from replay.quarter_car.rig import QuarterCarRig

FRF_CHECK_HZ = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 13.0, 16.0, 20.0, 25.0, 30.0)
"""Where the CLI measures the simulated frequency response against the closed form."""


def build_parser():
    from replay.road.inputs import BELGIAN_BLOCK_SPEED_MPS, INPUTS, PAPER_SINE_HZ

    parser = Parser(
        prog="python -m replay.quarter_car",
        description="Replay the paper's quarter car on one post over a road input, and check its frequency "
        "response against the closed form.",
    )
    choices = [name for name in INPUTS if name != "default-lap"] + ["belgian-block"]
    parser.add_argument("--input", choices=choices, default="sine", help="road input. Default: %(default)s")
    parser.add_argument("--frequency", type=float, default=PAPER_SINE_HZ, help="sine frequency, Hz. Default: 1")
    parser.add_argument("--crg", type=Path, help="OpenCRG road file for --input belgian-block")
    parser.add_argument(
        "--speed", type=float, default=BELGIAN_BLOCK_SPEED_MPS, help="speed over the CRG road, m/s. Default: 8.33"
    )
    parser.add_argument(
        "--setup", type=Path, help="quarter-car setup sheet. Default: replay/quarter_car/setups/quarter_car.toml"
    )
    parser.add_argument("--inerter", type=float, help="override the sheet's inerter, kg")
    parser.add_argument(
        "--out",
        type=folder_path,
        default=Path("logs") / "quarter_car",
        help=f"{OUT_WRITTEN_INTO}. Default: %(default)s",
    )
    return parser


@command
def main(argv=None) -> int:
    import json
    import sys

    from replay.engine.response import summary_metrics
    from replay.files import append_suffix, write_atomically
    from replay.output.record import channel_units, format_summary_table, write_parquet
    from replay.quarter_car.setup import QUARTER_CAR_BASELINE, load_quarter_car_setup
    from replay.road.crg import CrgError
    from replay.road.drive import DriveError
    from replay.road.inputs import INPUTS, belgian_block_drive, sine_drive
    from replay.sheets.sheet import SetupError, sheet_number

    args = build_parser().parse_args(argv)
    output_folder(args.out)
    try:
        setup = load_quarter_car_setup(args.setup or QUARTER_CAR_BASELINE)
        if args.inerter is not None:  # held to the range the sheet's inerter_kg is, as if the sheet said it
            inerter_kg = sheet_number("--inerter", "inerter_kg", args.inerter)
            setup = dataclasses.replace(setup, name=f"{setup.name}_inerter_{inerter_kg:g}kg", inerter_kg=inerter_kg)
        if args.input == "sine" and not 0 < args.frequency <= RIG_BANDWIDTH_HZ:
            raise ValueError(
                f"--frequency: expected a sine frequency in (0, {RIG_BANDWIDTH_HZ:g}] Hz (the rig's bandwidth), "
                f"got {args.frequency:g}"
            )
        if args.input == "belgian-block":
            if args.crg is None:
                raise CrgError("--crg: --input belgian-block needs the road file (e.g. examples/belgian_block.crg)")
            drive = belgian_block_drive(args.crg, speed_mps=args.speed)
        elif args.input == "sine":
            drive = sine_drive(args.frequency)
        else:
            drive = INPUTS[args.input]()
        rig = QuarterCarRig([setup])
        drive = rig.prepare(drive)
        qpos, qvel = rig.run(drive)
        measured = frequency_response(setup, FRF_CHECK_HZ)
    except (SetupError, CrgError, DriveError, DivergedError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    response = rig.response(drive, qpos, qvel, 0)
    linear = LinearQuarterCar.from_setup(rig.car, setup)
    closed = linear.transfer(np.array(FRF_CHECK_HZ))
    error = {name: float(np.max(np.abs(np.abs(measured[name]) / np.abs(closed[name]) - 1))) for name in closed}
    metrics = summary_metrics(response)
    record = {
        "setup_name": setup.name,
        "input": drive.name,
        "linear": dataclasses.asdict(linear),
        "modes": [{"frequency_hz": f, "damping_ratio": z} for f, z in linear.modes()],
        "resonances": {o: [{"frequency_hz": f, "gain": g} for f, g in resonances(linear, o)] for o in closed},
        "frequency_response_max_error": error,
        "metrics": metrics,
        "units": channel_units(metrics),
    }
    stem = args.out / f"{setup.name}_{drive.name}"
    paths = {suffix: append_suffix(stem, suffix) for suffix in (".summary.json", ".time.png", ".response.parquet")}
    frf_path = append_suffix(args.out / setup.name, ".frequency_response.png")
    write_atomically(paths[".summary.json"], json.dumps(record, indent=1, allow_nan=False) + "\n")
    time_png(paths[".time.png"], response, f"{setup.name} over {drive.name}")
    write_parquet(paths[".response.parquet"], response)
    frequency_response_png(frf_path, setup, np.array(FRF_CHECK_HZ), measured)
    print(format_summary_table({k: metrics[k] for k in ("travel_m", "tyre_deflection_m", "body_accel_mps2")}))
    for (f_hz, zeta), mode in zip(linear.modes(), ("body", "wheel hop"), strict=True):
        print(f"{mode} mode: {f_hz:.2f} Hz, damping ratio {zeta:.3f}")
    for output in closed:
        peaks = ", ".join(f"peak {g:.3f} at {f:.2f} Hz" for f, g in resonances(linear, output))
        print(f"{output} / road: {peaks or 'no peak'}")
    print(
        "simulated vs closed-form gain, 0.5-30 Hz, worst: "
        + ", ".join(f"{k} {100 * v:.3f} %" for k, v in error.items())
    )
    print("wrote " + ", ".join(str(path) for path in [*paths.values(), frf_path]))
    return 0
