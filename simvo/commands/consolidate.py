"""``simvo consolidate``: make the sensor_records.hdf5 files of datasets written before self-contained."""

from __future__ import annotations

NAME = "consolidate"
HELP = "rewrite each sensor_records.hdf5 under FOLDER self-contained (every trajectory inline, as Mid-Air's)"
DESCRIPTION = (
    "While simvo appends, sensor_records.hdf5 links to one file per trajectory in .sensor_records/ (crash-safe, "
    "concurrent appends); since this version a completed run leaves it self-contained. For folders written "
    "before, this copies every trajectory in, so HDF5 walkers (visititems, h5ls -r), f.copy('/'), h5repack and a "
    "copy of the file alone see every trajectory. Atomic (a new file renamed over the index); only files simvo "
    "wrote are replaced or removed; a file that is self-contained already is left as it is."
)


def add_arguments(p) -> None:
    p.add_argument("folder", help="a dataset root (every climate folder under it) or one climate folder")


def run(args) -> int:
    from simvo.errors import ConfigError
    from simvo.io import midair
    from simvo.io.output_policy import os_errors

    climates = midair.find_climates(args.folder)
    if not climates:
        raise ConfigError(f"{args.folder}: no Mid-Air climate folder (sensor_records.hdf5) under it")
    for climate in climates:
        with os_errors(str(climate)):
            if midair.finish_climate(climate):
                with midair.open_climate(climate) as c:
                    n = len(c.trajectory_names)
                print(f"consolidated {climate / midair.SENSOR_RECORDS}: {n} trajectories inline")
            else:
                print(f"{climate / midair.SENSOR_RECORDS}: self-contained already, left as it is")
    return 0
