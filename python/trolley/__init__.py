"""Attach to trolley's shared-memory bus: the fused pose and every other topic.

Units SI, world frame ENU (x east, y north, z up), body frame FLU, yaw 0 = east
counter-clockwise (REP-103). See ``Client`` and ``Subscriber``.

Threads: a Client and its Subscribers stay on the thread that made the Client (iceoryx2's
single-threaded service); open one Client per reading thread. ``Subscriber.wait`` releases the
GIL while it blocks.
"""

from ._messages import (
    MAX_METRICS,
    GnssFixType,
    Gear,
    HealthState,
    InsMode,
    PoseMode,
    gnss_valid,
    imu_valid,
    ins_flags,
    ins_valid,
    pose_flags,
    pose_inputs,
    vehicle_flags,
    vehicle_signal,
)
from .client import (
    Client,
    EstimatorStatus,
    GnssFix,
    Header,
    Health,
    ImuSample,
    InsSolution,
    PermissionDenied,
    Pose,
    Subscriber,
    TrolleyError,
    VehicleState,
    Verdict,
    age,
    library_version,
    to_numpy,
    verdict,
)

__all__ = [
    "Client", "Subscriber", "TrolleyError", "PermissionDenied", "Verdict", "age", "verdict",
    "to_numpy", "library_version", "Header", "Pose", "ImuSample", "GnssFix", "InsSolution",
    "VehicleState", "Health", "EstimatorStatus", "PoseMode", "InsMode", "GnssFixType", "Gear", "HealthState",
    "pose_flags", "pose_inputs", "imu_valid", "gnss_valid", "ins_valid", "ins_flags",
    "vehicle_flags", "vehicle_signal", "MAX_METRICS",
]
