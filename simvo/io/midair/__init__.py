"""Reader and writer of the Mid-Air dataset layout (FACTS section 1).

One *climate* folder ``<Env>/<condition>/`` holds ``sensor_records.hdf5`` with one group per
trajectory and the image folders (``color_left/trajectory_XXXX/NNNNNN.JPEG``, ``depth/...PNG``).

Conventions, reproduced exactly as on the real file and never "fixed" here:

* ground truth at 100 Hz, NED world at the trajectory start with yaw zero, FRD body;
  ``attitude`` is a w, x, y, z quaternion body->world;
* ``velocity`` and ``acceleration`` are central differences of position, in world axes;
* ``groundtruth/angular_velocity`` and ``imu/gyroscope`` are in **world** axes although their
  ``referential`` attribute says 'body' / 'local' (checked on the real file: they equal
  ``log(R_{k+1} R_{k-1}^T) / (2 dt)``); ``imu/accelerometer`` is in body axes;
* camera frame j is ground-truth row 4j (25 Hz camera, 100 Hz ground truth). simvo's
  closed-loop recordings may run the camera at another rate that divides 100 Hz; their
  ``camera_data`` group then carries a ``camera_rate_hz`` attribute and frame j is row
  ``j * 100 / camera_rate_hz`` (absent on Mid-Air's own files and on 25 Hz recordings);
* ``depth`` images hold Euclidean **range** in metres (focal point to surface, the dataset's
  FAQ), not planar z-depth; ``stereo_disparity`` is in pixels of the 1024 px images whatever the
  image size: ``f B / z`` with f = :data:`DISPARITY_FOCAL_PX` = 512 px and the stereo baseline B
  (1 m), so Mid-Air loaders read ``z = 512 / disparity``.

simvo also records what wrote a climate folder (ignored by Mid-Air clients, which only list the
file's groups): the root attribute :data:`DATASET_SETTINGS_ATTR` holds the settings every
trajectory of the file shares (scene, resolution, views, quality, simvo version, depth and
disparity conventions) and each group's attribute :data:`TRAJECTORY_SETTINGS_ATTR` the flight
it holds, both as JSON text; :func:`write_trajectory` refuses a group written with other settings.

Storage (simvo's writer): while a run appends, ``sensor_records.hdf5`` is an *index*: the file's
attributes and one entry per trajectory, an HDF5 external link to
``.sensor_records/trajectory_XXXX.hdf5`` beside it, which holds that trajectory's group. Adding a
trajectory writes its own file and a new index of a few KiB (no O(N) copy of the data), and a
killed write leaves the old index intact (:func:`~simvo.io.midair.writer.write_trajectory`); h5py
clients follow the links when they open a path, simvo's own reader resolves them itself, inside
the climate folder only (:func:`~simvo.io.midair.reader.linked_group`). The links are an
implementation detail of these concurrent, crash-safe appends: **when a run completes**
(``simvo generate``, each env recording) :func:`~simvo.io.midair.writer.finish_climate` rewrites
the file self-contained, groups inline as on the real file, so tools that walk a file
(``visititems``, ``h5ls -r``, ``f.copy("/")``, ``h5repack``) or are given the file alone see every
trajectory; ``simvo consolidate`` does it for folders written before. A later append keeps the
self-contained file's data where it is (hard-linked into the store) and links to it.
:func:`~simvo.io.midair.writer.consolidate` writes a self-contained copy elsewhere.

``camera_data`` lists all 8 views (:data:`VIEW_EXTENSIONS`) with Mid-Air's paths and
``local_position`` whichever images were written, as the real file does (its views whose images
are not downloaded are listed all the same); simvo's settings record says which views have
images (``views``), and :attr:`~simvo.io.midair.reader.MidAirTrajectory.views` reports those.

Modules: :mod:`~simvo.io.midair.format` (constants, records, path rules, the settings record),
:mod:`~simvo.io.midair.reader`, :mod:`~simvo.io.midair.writer` (every public name re-exported here)
and :mod:`~simvo.io.midair.merge` (``simvo merge``: shards of ``generate --shard`` joined into one).
"""

from __future__ import annotations

from simvo.io.midair.format import (  # noqa: F401
    CAMERA_RATE_HZ,
    CLIMATE_DIGIT,
    DATASET_SETTINGS_ATTR,
    DEPTH_DEFINITION,
    DISPARITY_DEFINITION,
    DISPARITY_FOCAL_PX,
    DISPARITY_REFERENCE_WIDTH_PX,
    GPS_RATE_HZ,
    GPS_SCALARS,
    GPS_VECTOR_ATTRS,
    GROUNDTRUTH_ATTRS,
    GT_RATE_HZ,
    GT_ROWS_PER_FRAME,
    GpsRecord,
    GroundTruth,
    IMU_ATTRS,
    ImuRecord,
    MAX_ABS_POSITION_M,
    SENSOR_RECORDS,
    TRAJECTORY_STORE,
    TRAJECTORY_SETTINGS_ATTR,
    TrajectoryRecord,
    VIEW_EXTENSIONS,
    _XYZ_WORLD,
    _check_relpath_text,
    _set_settings,
    _settings_of,
    decode_path,
    gt_rows_per_frame,
    image_relpath,
    refuse_foreign_index,
    safe_relpath,
    settings_differences,
    settings_record,
    trajectory_name,
)
from simvo.io.midair.reader import (  # noqa: F401
    MidAirClimate,
    MidAirTrajectory,
    _check_positions,
    _require,
    _row_text,
    find_climates,
    has_trajectory,
    kitti_camera_poses,
    linked_group,
    open_climate,
    read_settings,
)
from simvo.io.midair.writer import (  # noqa: F401
    _FileLock,
    _check_rows,
    _set_attrs,
    _write_group,
    check_dataset_settings,
    IMAGE_FILES_KEY,
    SCENE_SIDECAR,
    climate_lock,
    commit_trajectory,
    consolidate,
    finish_climate,
    folder_files,
    image_files_problem,
    is_self_contained,
    scene_sidecar,
    trajectory_store,
    write_trajectory,
)
