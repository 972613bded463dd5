//! Where a drive's messages go — the Foxglove channels, the ROS 2 channels, a recorder — so
//! that a live tap, an export and a recorder feed any of them the same way.

use crate::Channels;
use trolley_msgs::{GnssFix, Health, ImuSample, InsSolution, Pose, VehicleState};

/// Where drained messages go. Defaults ignore them.
pub trait Sink {
    /// A fused pose.
    fn pose(&mut self, _p: &Pose) {}
    /// A GNSS fix.
    fn gnss(&mut self, _g: &GnssFix) {}
    /// An INS solution.
    fn ins(&mut self, _i: &InsSolution) {}
    /// A vehicle state.
    fn vehicle(&mut self, _v: &VehicleState) {}
    /// An IMU sample (only when the tap subscribed to the IMU).
    fn imu(&mut self, _m: &ImuSample) {}
    /// A health report.
    fn health(&mut self, _h: &Health) {}
}

impl Sink for Channels {
    fn pose(&mut self, p: &Pose) {
        Channels::pose(self, p);
    }
    fn gnss(&mut self, g: &GnssFix) {
        Channels::gnss(self, g);
    }
    fn ins(&mut self, i: &InsSolution) {
        Channels::ins(self, i);
    }
    fn vehicle(&mut self, v: &VehicleState) {
        Channels::vehicle(self, v);
    }
    fn health(&mut self, h: &Health) {
        Channels::health(self, h);
    }
}
