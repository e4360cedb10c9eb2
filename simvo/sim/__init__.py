"""The simulator: scenes, the quadrotor, flight specs, the planner, the controller and physics.

This is the only package that imports mujoco. Public names are loaded lazily so that
``simvo.sim.flight_spec`` and ``simvo.sim.planner`` (numpy/scipy only) stay cheap to import.

Frames everywhere here: MuJoCo z-up world (x north, y west, z up), FLU body; metres, seconds,
radians. Conversion to Mid-Air's NED/FRD happens in the writer (``simvo.geometry.zup_flu_to_ned_frd``).

Layer 1 of the package (README "Layout"): imports only its own layer and the foundation (geometry,
trajectory, errors, config, resources, rates); `tests/test_layers.py` checks it.
"""

from __future__ import annotations

import importlib

import simvo  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

_EXPORTS = {
    "build_scene": "scene", "SceneBundle": "scene", "SpawnPose": "scene", "SceneBounds": "scene",
    "configure_onboard_rendering": "scene", "CONDITION_DIGIT": "scene", "CONDITIONS": "scene",
    "SEASONS": "scene", "SCENE_NAMES": "scene", "CLASS_NAMES": "scene", "CLASS_IDS": "scene",
    "DroneModel": "drone", "DroneState": "drone", "drone_from_model": "drone", "HOVER_THRUST_N": "drone",
    "MOTOR_NAMES": "drone",
    "FlightSpec": "flight_spec", "WaypointFlight": "flight_spec", "RandomExploreFlight": "flight_spec",
    "MotionFlight": "flight_spec", "Waypoint": "flight_spec", "YawMode": "flight_spec", "Rates": "flight_spec",
    "load_flight_spec": "flight_spec", "parse_flight_spec": "flight_spec", "FLIGHTS_DIR": "flight_spec",
    "Reference": "planner", "Setpoint": "planner", "plan_reference": "planner",
    "CascadedController": "controller", "ControllerGains": "controller",
    "DroneSim": "physics", "FlightRecord": "physics", "simulate_flight": "physics",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'simvo.sim' has no attribute {name!r}")
    return getattr(importlib.import_module(f"simvo.sim.{module}"), name)
