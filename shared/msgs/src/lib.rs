//! Message contracts of trolley.
//!
//! Every payload is a fixed-size `#[repr(C)]` struct deriving iceoryx2's `ZeroCopySend`, with an
//! explicit, versioned type name (`trolley::Pose/v1`) so that a C or C++ subscriber can attach by
//! name after mirroring the struct. Changing a layout means a new version in the type name.
//!
//! Conventions on every message (REP-103):
//! * units SI: metres, seconds, m/s, m/s², rad, rad/s; latitude/longitude in degrees (WGS-84) and
//!   altitude in metres above the ellipsoid, as in `poses.csv` and ROS `NavSatFix`;
//! * world frame ENU (x east, y north, z up), local tangent plane at the datum;
//! * body frame FLU (x forward, y left, z up);
//! * yaw 0 = east, counter-clockwise positive, in (−π, π];
//! * quaternions scalar-last `[x, y, z, w]`, rotating body (FLU) vectors into the world (ENU);
//! * covariance matrices row-major, in the order given by each field's documentation.
//!
//! Sensor conventions (NED, FRD, degrees) never appear here: the drivers convert once.

mod gnss;
mod header;
mod health;
mod imu;
mod input;
mod ins;
pub mod layout;
mod pose;
mod status;
mod text;
pub mod time;
mod vehicle;

pub use gnss::{GnssFix, GnssFixType, gnss_valid};
pub use header::{Header, Message, now_monotonic_ns, now_realtime_ns};
pub use health::{Health, HealthState, MAX_METRICS, Metric};
pub use imu::{ImuSample, imu_valid};
pub use input::{Input, PerSource, Source};
pub use ins::{InsMode, InsSolution, ins_flags, ins_valid};
pub use pose::{Pose, PoseMode, pose_flags, pose_inputs};
pub use status::{
    AidRecord, Arrival, CalibrationRecord, EstimatorStatus, InputRecord, MAX_AIDS, MAX_CALIBRATION,
    SpeedSign, Verdict,
};
pub use text::{text_from_bytes, text_to_bytes};
pub use time::Nanos;
pub use vehicle::{Gear, Signal, VehicleState, vehicle_flags, vehicle_signal};

#[cfg(test)]
mod layout_tests {
    //! Pins sizes, alignments and type names: an accidental layout change fails here, and a
    //! deliberate one must bump the version in the type name (and the C/C++ mirrors).
    use super::*;
    use core::mem::{align_of, size_of};
    use iceoryx2::prelude::ZeroCopySend;

    fn check<T: Message>(size: usize, name: &str) {
        assert_eq!(size_of::<T>(), size, "size of {name}");
        assert_eq!(align_of::<T>(), 8, "alignment of {name}");
        assert_eq!(T::TYPE_NAME, name);
        // SAFETY: type_name has no preconditions; it is unsafe only because implementors promise
        // uniqueness.
        assert_eq!(unsafe { <T as ZeroCopySend>::type_name() }, name);
        // No padding anywhere (tail included): `layout::tests` checks that the fields tile it.
        let l = layout::ALL
            .iter()
            .find(|l| l.type_name == name)
            .expect("a layout table");
        assert_eq!(l.size, size, "{name}: layout table");
    }

    #[test]
    fn header_layout() {
        assert_eq!(size_of::<Header>(), 40);
        assert_eq!(align_of::<Header>(), 8);
    }

    #[test]
    fn payload_layouts_and_type_names() {
        check::<ImuSample>(168, "trolley::ImuSample/v1");
        check::<GnssFix>(192, "trolley::GnssFix/v1");
        check::<InsSolution>(248, "trolley::InsSolution/v1");
        check::<VehicleState>(216, "trolley::VehicleState/v1");
        check::<EstimatorStatus>(2808, "trolley::EstimatorStatus/v1");
        check::<Pose>(864, "trolley::Pose/v1");
        check::<Health>(1256, "trolley::Health/v1");
    }

    #[test]
    fn json_of_health_names_metrics() {
        let mut h = Health::new("pacmod");
        h.set("frames_hz", 700.0);
        h.set_last_error("bus off");
        let j = serde_json::to_value(h).unwrap();
        assert_eq!(j["process"], "pacmod");
        assert_eq!(j["metrics"]["frames_hz"], 700.0);
        assert_eq!(j["last_error"], "bus off");
        assert_eq!(j["state"], "starting");
    }
}
