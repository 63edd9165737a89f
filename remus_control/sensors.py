"""Sensor models: what an autopilot sees of the state, when, and how noisily.

A :class:`SensorSuite` is a set of :class:`Channel` s, each measuring some of the 12
states with its own white noise (standard deviation), constant bias, update period and
latency: a channel *captures* the true state (plus noise and bias) every ``period_s``
and the capture becomes visible to the autopilot ``latency_s`` later (at most one
period: one capture in flight). Between updates the last visible value is held. The
closed loop (:mod:`remus_control.closedloop`) carries the captured and visible values;
this module only lays out, per plant step, which states are captured or released and
the noise of each capture (seeded: the same seed gives the same noise).

The default suite, :data:`REMUS_SUITE`, is REMUS 100-class (figures in
``docs/sensors.md``, with where they come from): a pressure depth sensor, an AHRS for
roll, pitch and heading with its rate gyros, and a Doppler velocity log for u, v, w.
States no sensor measures (x and y: no position fix under water) are passed through
untouched; no shipped autopilot uses them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from .errors import ArgumentError, DesignError
from .model import STATE_INDEX, STATE_NAMES
from .parameters import is_number

__all__ = [
    "GROUND_REFERENCED",
    "Channel",
    "SensorSuite",
    "REMUS_SUITE",
    "IDEAL",
    "SUITES",
    "CHANNEL_KEYS",
    "SensorPlan",
    "capture_flags",
    "suite_from_table",
]

DEG = math.pi / 180
#: States the DVL's bottom track measures over the ground (the model's are through the water).
GROUND_REFERENCED = ("u", "v", "w")


@dataclass(frozen=True)
class Channel:
    """One sensor: the states it measures and its noise, bias, update period and latency (SI, rad).

    Attributes
    ----------
    name : str
    states : tuple of str
        State names it measures (``STATE_NAMES``).
    noise : tuple of float
        White-noise standard deviation of each state's measurement (m, m/s, rad, rad/s).
    bias : tuple of float
        Constant offset of each measurement (same units).
    period_s : float or None
        Time between captures; None: every autopilot sample.
    latency_s : float
        From capture to visible (at most ``period_s``).
    """

    name: str
    states: tuple
    noise: tuple
    bias: tuple
    period_s: float | None = None
    latency_s: float = 0.0

    def __post_init__(self):
        for s in self.states:
            if s not in STATE_INDEX:
                raise ArgumentError(f"unknown state {s!r} (states: {', '.join(STATE_NAMES)})", where=f"sensor {self.name}")
        if len(self.noise) != len(self.states) or len(self.bias) != len(self.states):
            raise ArgumentError("needs one noise and one bias per state", where=f"sensor {self.name}")
        if self.period_s is not None and not self.period_s > 0:
            raise ArgumentError(f"period must be > 0 s, got {self.period_s}", where=f"sensor {self.name}")
        if self.latency_s < 0 or (self.period_s is not None and self.latency_s > self.period_s + 1e-12):
            raise ArgumentError(
                f"latency {self.latency_s} s must be in [0, period {self.period_s} s] (one capture in flight)",
                where=f"sensor {self.name}",
            )


#: The keys of a channel in a design file's ``[sensors.<channel>]`` table (file units: m, deg, s).
CHANNEL_KEYS = ("noise", "bias", "period_s", "latency_s")


@dataclass(frozen=True)
class SensorPlan:
    """Per plant step of one run: which states are captured and released, and each capture's noise + bias."""

    capture: np.ndarray  # (n, 12) of 0/1
    release: np.ndarray  # (n, 12) of 0/1
    noise: np.ndarray  # (n, 12), nonzero only where captured


@dataclass(frozen=True)
class SensorSuite:
    """The sensors of a vehicle, with a noise scale (0: noise off, biases kept) and the seed of the noise."""

    channels: tuple = ()
    noise_scale: float = 1.0
    seed: int = 0
    name: str = "custom"
    sources: dict = field(default_factory=dict, compare=False, hash=False)

    def with_seed(self, seed: int, noise_scale: float | None = None) -> SensorSuite:
        """The same sensors with another noise seed (and scale)."""
        return replace(self, seed=int(seed), noise_scale=self.noise_scale if noise_scale is None else float(noise_scale))

    def std(self, state: str) -> float:
        """Noise standard deviation of a state's measurement, scaled (0 when no channel measures it)."""
        for c in self.channels:
            if state in c.states:
                return self.noise_scale * c.noise[c.states.index(state)]
        return 0.0

    def period(self, state: str, sample_time: float) -> float:
        """Update period of a state's measurement (s; the autopilot's sample time for an every-sample channel)."""
        for c in self.channels:
            if state in c.states:
                return c.period_s if c.period_s is not None else sample_time
        return sample_time

    def plan(self, n: int, n_sub: int, dt: float) -> SensorPlan:
        """The capture/release flags and noise for ``n`` plant steps of ``dt`` with a sample every ``n_sub`` steps.

        A channel's period and latency are rounded to whole plant steps (a period of
        at least one step); its captures start at step 0, so a latency-free channel
        updated every sample is seen exactly at each sample instant.
        """
        capture, release = capture_flags(self.channels, n, n_sub, dt)
        return SensorPlan(capture, release, self.noise(n, n_sub, dt))

    def noise(self, n: int, n_sub: int, dt: float, out: np.ndarray | None = None) -> np.ndarray:
        """Each plant step's capture noise plus bias, shape ``(n, 12)``: nonzero only where a channel captures.

        ``out``: an ``(n, 12)`` array (or view) of zeros to write into instead (a closed loop's
        sequence, which then needs no copy); its other entries are left as they are.
        """
        noise = np.zeros((n, len(STATE_NAMES))) if out is None else out
        rng = np.random.default_rng([int(self.seed), 7919])
        for c in self.channels:
            cols = [STATE_INDEX[s] for s in c.states]
            every = _every(c, n_sub, dt)
            # drawn for every channel, so its noise does not shift the others'
            draws = rng.standard_normal((-(-n // every), len(cols)))
            value = self.noise_scale * draws * np.asarray(c.noise) + np.asarray(c.bias)
            noise[::every, cols] = value
        return noise

    def describe(self) -> list[dict]:
        """The channels in file units, for reports."""
        out = []
        for c in self.channels:
            units = [
                "m"
                if s in ("x", "y", "z")
                else "m/s"
                if s in ("u", "v", "w")
                else "deg"
                if s in ("phi", "theta", "psi")
                else "deg/s"
                for s in c.states
            ]
            scale = [1.0 if u.startswith("m") else 1 / DEG for u in units]
            out.append(
                {
                    "channel": c.name,
                    "states": list(c.states),
                    "noise": [self.noise_scale * v * k for v, k in zip(c.noise, scale)],
                    "bias": [v * k for v, k in zip(c.bias, scale)],
                    "units": units,
                    "period_s": c.period_s,
                    "latency_s": c.latency_s,
                    "source": self.sources.get(c.name, ""),
                }
            )
        return out


def _every(c: Channel, n_sub: int, dt: float) -> int:
    """A channel's capture period in plant steps (at least one)."""
    return n_sub if c.period_s is None else max(1, int(round(c.period_s / dt)))


def capture_flags(channels: tuple, n: int, n_sub: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Capture and release flags of ``channels`` per plant step, each ``(n, 12)`` of 0/1, read-only.

    A state no channel measures is captured and released at every step (seen exactly).
    Step k's flags depend on k alone (every channel's captures start at step 0), so these
    are the first ``n`` rows of flags made once for a power-of-two number of steps at least
    ``n``: a Monte Carlo campaign's runs, whose lengths differ with their steps, share
    one or two of them (one per length had missed the cache at a third of the runs).
    """
    capture, release = _flags(channels, 1 << max(0, n - 1).bit_length(), n_sub, dt)
    return capture[:n], release[:n]


@lru_cache(maxsize=32)
def _flags(channels: tuple, n: int, n_sub: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    nx = len(STATE_NAMES)
    capture = np.ones((n, nx))  # unmeasured states: passed through at every step
    release = np.ones((n, nx))
    for c in channels:
        cols = [STATE_INDEX[s] for s in c.states]
        every = _every(c, n_sub, dt)
        lag = min(every, int(round(c.latency_s / dt)))
        cap = np.zeros(n)
        cap[::every] = 1.0
        rel = np.zeros(n)
        rel[lag::every] = 1.0
        capture[:, cols] = cap[:, None]
        release[:, cols] = rel[:, None]
    capture.flags.writeable = False
    release.flags.writeable = False
    return capture, release


#: Every state seen exactly, at every plant step (the simulator's state vector).
IDEAL = SensorSuite((), name="ideal")

#: REMUS 100-class sensors (docs/sensors.md gives the sources and what the figures mean).
REMUS_SUITE = SensorSuite(
    (
        Channel("depth", ("z",), (0.01,), (0.0,), 0.1, 0.0),
        Channel("ahrs", ("phi", "theta", "psi"), (0.1 * DEG, 0.1 * DEG, 0.5 * DEG), (0.0, 0.0, 0.0), 0.02, 0.02),
        Channel("gyro", ("p", "q", "r"), (0.1 * DEG, 0.1 * DEG, 0.1 * DEG), (0.0, 0.0, 0.0), 0.02, 0.02),
        Channel("dvl", ("u", "v", "w"), (0.005, 0.005, 0.005), (0.0, 0.0, 0.0), 0.2, 0.1),
    ),
    name="remus100",
    sources={
        "depth": "strain-gauge pressure sensor, 0.01 m noise at 10 Hz (REMUS 100-class; see docs/sensors.md)",
        "ahrs": "AHRS (the Crossbow DMU-AHRS of the seed paper, section 9): 0.1 deg roll/pitch, 0.5 deg heading, 50 Hz",
        "gyro": "the AHRS's rate gyros: 0.1 deg/s, 50 Hz",
        "dvl": "1.2 MHz Doppler velocity log: 5 mm/s at 5 Hz, 0.1 s latency",
    },
)

#: The named suites a design file's ``[sensors] suite`` may pick.
SUITES = {"remus100": REMUS_SUITE, "ideal": IDEAL}


def _file_scale(state: str) -> float:
    """SI per file unit of a state's measurement: m and m/s as they are, angles and rates in degrees."""
    return DEG if state in ("phi", "theta", "psi", "p", "q", "r") else 1.0


def suite_from_table(where: str, table, sample_time: float) -> SensorSuite:
    """The ``[sensors]`` table of a design file: ``suite`` (default ``remus100``) and per-channel overrides.

    A channel table (``[sensors.dvl]``) may set ``noise`` and ``bias`` (one number per
    state, file units: m, m/s, deg, deg/s), ``period_s`` and ``latency_s``; errors name the key.
    """
    if table is None:
        return REMUS_SUITE
    if not isinstance(table, dict):
        raise DesignError(f"[sensors] must be a table, got {table!r}", where=where)
    name = table.get("suite", "remus100")
    if name not in SUITES:
        raise DesignError(f"key 'sensors.suite' = {name!r}; allowed: {', '.join(SUITES)}", where=where)
    base = SUITES[name]
    channels = {c.name: c for c in base.channels}
    for key, value in table.items():
        if key == "suite":
            continue
        if key not in channels:
            allowed = ", ".join(["suite", *channels])
            raise DesignError(f"unknown key 'sensors.{key}' (allowed: {allowed})", where=where)
        if not isinstance(value, dict):
            raise DesignError(f"'sensors.{key}' must be a table", where=where)
        c = channels[key]
        changes = {}
        for k, v in value.items():
            full = f"sensors.{key}.{k}"
            if k not in CHANNEL_KEYS:
                raise DesignError(f"unknown key {full!r} (allowed: {', '.join(CHANNEL_KEYS)})", where=where)
            if k in ("noise", "bias"):
                if not (isinstance(v, list) and len(v) == len(c.states) and all(is_number(x) and math.isfinite(x) for x in v)):
                    raise DesignError(
                        f"key {full!r} needs {len(c.states)} finite numbers ({', '.join(c.states)}), got {v!r}", where=where
                    )
                if k == "noise" and any(x < 0 for x in v):
                    raise DesignError(f"key {full!r} must be >= 0 (standard deviations), got {v!r}", where=where)
                changes[k] = tuple(float(x) * _file_scale(s) for x, s in zip(v, c.states))
            else:
                if not (is_number(v) and math.isfinite(v) and 0 <= v <= 10):
                    raise DesignError(f"key {full!r} must be a number of seconds in [0, 10], got {v!r}", where=where)
                changes[k] = float(v)
        try:
            channels[key] = replace(c, **changes)
        except ArgumentError as exc:
            raise DesignError(f"[sensors.{key}]: {exc.why}", where=where) from None
    return replace(base, channels=tuple(channels.values()))
