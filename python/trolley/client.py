"""Client and Subscriber: join the bus domain, wait for samples, read the newest."""

from __future__ import annotations

import ctypes
import enum
import math
import time
from typing import Generic, Optional, Sequence, Type, TypeVar

from . import _messages as m
from ._lib import E_PERMISSION, NO_DATA, OK, TIMEOUT, lib


class TrolleyError(RuntimeError):
    """A failed library call: ``status`` is the code, the message says what and why."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


class PermissionDenied(TrolleyError, PermissionError):
    """The bus belongs to another user (owner-only files): run as the user of the services."""


def _check(status: int, doing: str) -> int:
    if status < 0:
        text = f"{doing}: {lib.trolley_last_error().decode(errors='replace')}"
        raise (PermissionDenied if status == E_PERMISSION else TrolleyError)(status, text)
    return status


class Header(m.Header):
    """Common header of every message (``host_mono_ns``: CLOCK_MONOTONIC ns)."""


class Pose(m.Pose):
    """The fused pose, with SI shortcuts: ``east``/``north``/``up`` (m, ENU), ``yaw`` (rad,
    0 = east, CCW), ``speed`` (m/s horizontal), ``t`` (s, host real time of publication)."""

    TOPIC = "trolley/estimator/pose"

    @property
    def seq(self) -> int:
        return self.header.seq

    @property
    def t(self) -> float:
        return self.header.host_real_ns / 1e9

    @property
    def east(self) -> float:
        return self.position_enu[0]

    @property
    def north(self) -> float:
        return self.position_enu[1]

    @property
    def up(self) -> float:
        return self.position_enu[2]

    @property
    def yaw(self) -> float:
        return self.ypr[0]

    @property
    def speed(self) -> float:
        ve, vn = self.velocity_enu[0], self.velocity_enu[1]
        return math.sqrt(ve * ve + vn * vn)

    @property
    def mode_name(self) -> str:
        return lib.trolley_pose_mode_name(self.mode).decode()

    @property
    def age_s(self) -> float:
        return age(self)


class ImuSample(m.ImuSample):
    """IMU sample (m/s², rad/s, FLU)."""

    TOPIC = "trolley/vn300/imu"


class GnssFix(m.GnssFix):
    """Raw GNSS fix of one receiver."""

    TOPIC = "trolley/vn300/gnss"


class InsSolution(m.InsSolution):
    """The VN-300's own fused solution."""

    TOPIC = "trolley/vn300/ins"


class VehicleState(m.VehicleState):
    """PacMOD drive-by-wire state (rad, m/s; left turn positive)."""

    TOPIC = "trolley/pacmod/vehicle"


class Health(m.Health):
    """A process's health report (topic ``trolley/<process>/health``: pass it to subscribe)."""


class EstimatorStatus(m.EstimatorStatus):
    """What the estimator did with each input stream and each kind of update, once a second:
    arrivals and refusals, and the last update's innovation, its variance and test ratio."""

    TOPIC = "trolley/estimator/status"


T = TypeVar("T", bound=ctypes.Structure)

# Longest single blocking call: Ctrl-C is seen between calls.
_SLICE_S = 0.1


class Subscriber(Generic[T]):
    """A reader of one topic. Samples come oldest first; a reader that falls behind loses the
    oldest (the bus never waits for it) and counts them in ``lost``."""

    def __init__(self, handle: ctypes.c_void_p, cls: Type[T]):
        self._h = handle
        self._cls = cls
        size = lib.trolley_subscriber_payload_size(handle)
        if size != ctypes.sizeof(cls):
            lib.trolley_subscriber_close(handle)
            raise TrolleyError(-1, f"topic carries {lib.trolley_subscriber_type_name(handle)}, "
                                   f"not {cls.__name__}")

    def wait(self, timeout: Optional[float] = None) -> Optional[T]:
        """The next sample, blocking (without holding the GIL) for at most ``timeout`` seconds
        (None: no limit); None when nothing arrived in time."""
        deadline = None if timeout is None else time.monotonic() + timeout
        out = self._cls()
        while True:
            left = _SLICE_S if deadline is None else min(_SLICE_S, deadline - time.monotonic())
            s = _check(lib.trolley_subscriber_wait(self._handle(), ctypes.byref(out),
                                                   ctypes.sizeof(out), max(0, int(left * 1e9))),
                       "wait")
            if s == OK:
                return out
            if deadline is not None and time.monotonic() >= deadline:
                return None

    def try_next(self) -> Optional[T]:
        """The next sample if one is waiting; never blocks."""
        return self._read(lib.trolley_subscriber_try_next, "try_next")

    def latest(self) -> Optional[T]:
        """The newest sample received so far (older unread ones are skipped); never blocks."""
        return self._read(lib.trolley_subscriber_latest, "latest")

    @property
    def received(self) -> int:
        """Samples received since the subscriber opened."""
        return lib.trolley_subscriber_received(self._handle())

    @property
    def lost(self) -> int:
        """Samples the bus dropped while this subscriber was behind."""
        return lib.trolley_subscriber_lost(self._handle())

    def close(self) -> None:
        """Unsubscribes (also on garbage collection)."""
        if self._h:
            lib.trolley_subscriber_close(self._h)
            self._h = None

    def __del__(self):
        self.close()

    def _handle(self) -> ctypes.c_void_p:
        if not self._h:
            raise TrolleyError(-1, "subscriber is closed")
        return self._h

    def _read(self, f, doing: str) -> Optional[T]:
        out = self._cls()
        s = _check(f(self._handle(), ctypes.byref(out), ctypes.sizeof(out)), doing)
        return out if s == OK else None


class Client:
    """A joined bus domain: ``TROLLEY_BUS_PREFIX`` / ``TROLLEY_BUS_ROOT`` like every trolley
    process. Raises PermissionDenied at once when another user owns the bus."""

    def __init__(self, node_name: str = "py_client"):
        h = ctypes.c_void_p()
        _check(lib.trolley_client_open(node_name.encode(), ctypes.byref(h)), "join the bus")
        self._h = h
        self._subs: list = []

    def subscribe(self, cls: Type[T] = Pose, topic: Optional[str] = None) -> Subscriber[T]:
        """A subscriber of ``topic`` (default: the topic that carries ``cls``)."""
        if self._h is None:
            raise TrolleyError(-1, "client is closed")
        topic = topic or getattr(cls, "TOPIC", None)
        if topic is None:
            raise TrolleyError(-1, f"{cls.__name__} needs a topic name")
        h = ctypes.c_void_p()
        _check(lib.trolley_subscribe(self._h, topic.encode(), ctypes.byref(h)), "subscribe")
        sub = Subscriber(h, cls)
        self._subs.append(sub)
        return sub

    def cleanup_dead_nodes(self) -> None:
        """Removes what crashed processes left behind (about once a second while silent)."""
        if self._h is not None:
            lib.trolley_client_cleanup_dead_nodes(self._h)

    def close(self) -> None:
        """Closes the subscribers and leaves the bus."""
        for s in self._subs:
            s.close()
        self._subs.clear()
        if self._h is not None:
            lib.trolley_client_close(self._h)
            self._h = None

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        self.close()


def age(msg: ctypes.Structure) -> float:
    """Seconds since the message's ``header.host_mono_ns``."""
    return lib.trolley_age_s(ctypes.byref(msg.header))


class Verdict(enum.IntEnum):
    """Whether a pose may be acted on (``verdict``)."""

    USABLE = 0
    STALE = 1
    INITIALIZING = 2
    INPUT_TIMED_OUT = 3


def verdict(pose: m.Pose, max_age_s: float = 0.05) -> Verdict:
    """At most ``max_age_s`` old, initialised, IMU and vehicle inputs alive."""
    return Verdict(lib.trolley_pose_verdict(ctypes.byref(pose), max_age_s))


def library_version() -> str:
    """libtrolley's version."""
    return lib.trolley_version().decode()


def to_numpy(samples: Sequence[ctypes.Structure]):
    """The samples as one NumPy structured array (field names and nesting as the structs),
    e.g. ``a = to_numpy(poses); a["position_enu"][:, 0]`` is every east coordinate (m)."""
    import numpy as np

    if not samples:
        raise ValueError("to_numpy needs at least one sample")
    dtype = np.dtype(type(samples[0]))
    return np.frombuffer(b"".join(bytes(s) for s in samples), dtype=dtype)
