"""Faults injected into any navigation source (after ArduPilot SITL's simulated vision odometry).

Each fault wraps a source (:mod:`simvo.flight.sources`) and changes what it reports, never the
truth: the flight stack must notice (its innovation gate and fault detection) or fly on it.

============  ======================================================================  ============
name          what it does                                                             parameter
============  ======================================================================  ============
``scale``     metric translations times a factor (a mis-scaled VO), and a direction's   factor (1.5)
              ground ratio (distance over height) with its sigma
``latency``   every measurement delivered ``value`` s late, stamped with its frame's    seconds (0.2)
              time (the filter fuses it at that time)
``dropout``   no measurement for ``value`` s out of every 2 s, from t = 1 s             seconds (1.0)
``diverge``   a translation bias growing at ``value`` m/s per second (slow divergence)  m/s^2 (0.2)
``jump``      one step ``value`` m sideways at t = 2 s (a relocalisation jump)           metres (1.0)
``freeze``    from t = 2 s the output stops changing: zero motion reported, with the    -
              source's usual covariance (a frozen VO; a direction's ground ratio 0)
============  ======================================================================  ============

A VO of translation over height (``motion_over_height`` measurements) takes the same faults; ``diverge``
and ``jump`` are then in heights above the ground instead of metres (2-6 m on the low missions).

``parse_fault("scale:1.5")`` builds a :class:`FaultSpec`; ``FaultSpec.wrap(source)`` applies it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simvo.errors import ConfigError
from simvo.flight.sources import NavMeasurement, SourceInputs

#: fault name -> default parameter
FAULTS: dict[str, float] = {"scale": 1.5, "latency": 0.2, "dropout": 1.0, "diverge": 0.2, "jump": 1.0, "freeze": 0.0}
#: bounds of each parameter (inclusive)
_BOUNDS = {"scale": (0.01, 100.0), "latency": (0.0, 0.45), "dropout": (0.0, 2.0), "diverge": (0.0, 10.0),
           "jump": (0.0, 100.0), "freeze": (0.0, 0.0)}


@dataclass(frozen=True)
class FaultSpec:
    """A fault by name with its parameter (module docstring table)."""

    name: str
    value: float

    def __post_init__(self):
        if self.name not in FAULTS:
            raise ConfigError(f"unknown fault {self.name!r}: choose from {', '.join(FAULTS)}")
        lo, hi = _BOUNDS[self.name]
        if not np.isfinite(self.value) or not lo <= self.value <= hi:
            raise ConfigError(f"fault {self.name}: parameter {self.value!r} outside [{lo:g}, {hi:g}]")

    @property
    def label(self) -> str:
        return self.name if self.name == "freeze" else f"{self.name}:{self.value:g}"

    def wrap(self, source):
        return FaultySource(source, self)


def parse_fault(text: str) -> FaultSpec:
    """``name`` or ``name:value`` (e.g. ``latency:0.1``) -> :class:`FaultSpec` (ConfigError otherwise)."""
    name, _, value = str(text).strip().partition(":")
    if name not in FAULTS:
        raise ConfigError(f"unknown fault {name!r}: choose from {', '.join(FAULTS)}")
    try:
        v = float(value) if value else FAULTS[name]
    except ValueError:
        raise ConfigError(f"fault {name}: {value!r} is not a number") from None
    return FaultSpec(name, v)


class FaultySource:
    """``source`` with ``fault`` applied to its measurements (module docstring)."""

    def __init__(self, source, fault: FaultSpec):
        self.source = source
        self.fault = fault
        self.needs_truth = source.needs_truth
        self.name = f"{getattr(source, 'name', 'source')}+{fault.label}"

    def reset(self, inputs: SourceInputs, rng) -> None:
        self.source.reset(inputs, rng)
        self._t0 = float(inputs.t_s)
        self._queue: list[tuple[float, NavMeasurement]] = []
        self._jumped = False

    def update(self, inputs: SourceInputs) -> list[NavMeasurement]:
        t = float(inputs.t_s)
        out = [self._apply(m, t - self._t0) for m in self.source.update(inputs)]
        f = self.fault
        if f.name == "latency":
            self._queue += [(m.t_s + f.value, m) for m in out]
            ready = [m for due, m in self._queue if due <= t + 1e-9]
            self._queue = [(due, m) for due, m in self._queue if due > t + 1e-9]
            return ready
        if f.name == "dropout":
            since = t - self._t0 - 1.0
            if since >= 0.0 and since % 2.0 < f.value:
                return []
        return out

    def _apply(self, m: NavMeasurement, t_rel_s: float) -> NavMeasurement:
        f = self.fault
        if f.name == "scale" and m.ground_ratio is not None:
            m = m.delayed(ground_ratio=m.ground_ratio * f.value,
                          ground_ratio_sigma=None if m.ground_ratio_sigma is None else m.ground_ratio_sigma * f.value)
        if m.kind not in ("motion", "motion_over_height") or m.translation_ref is None:
            if f.name == "freeze" and t_rel_s >= 2.0 and (m.R_ref_cur is not None or m.ground_ratio is not None):
                return m.delayed(R_ref_cur=None if m.R_ref_cur is None else np.eye(3),
                                 translation_ref=None if m.kind != "direction" else m.translation_ref,
                                 ground_ratio=None if m.ground_ratio is None else 0.0)
            return m
        t = np.asarray(m.translation_ref, float)
        dt = m.t_s - m.t_ref_s
        if f.name == "scale":
            t = t * f.value
        elif f.name == "diverge":
            t = t + np.array([f.value * t_rel_s * dt, 0.0, 0.0])  # camera x: sideways
        elif f.name == "jump" and not self._jumped and t_rel_s >= 2.0:
            self._jumped = True
            t = t + np.array([f.value, 0.0, 0.0])
        elif f.name == "freeze" and t_rel_s >= 2.0:
            return m.delayed(translation_ref=np.zeros(3), R_ref_cur=np.eye(3))
        else:
            return m
        return m.delayed(translation_ref=t)
