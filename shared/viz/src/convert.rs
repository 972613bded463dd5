//! Message conversions: trolley (SI, ENU/FLU) → Foxglove's well-known schemas.

use foxglove::messages::{
    Color, CubePrimitive, FrameTransform, FrameTransforms, LocationFix, Pose as FgPose,
    PoseInFrame, Quaternion, SceneEntity, SceneUpdate, Timestamp, Vector3,
};
use trolley_msgs::{GnssFix, Header, InsSolution, Pose, gnss_valid, ins_valid};

/// The world frame (ENU about the datum).
pub const MAP: &str = "map";
/// The cart's reference point (rear-axle centre), FLU.
pub const BASE_LINK: &str = "base_link";

/// `LocationFix.position_covariance_type`: the full 3×3 is known.
const COVARIANCE_KNOWN: i32 = 3;
/// `LocationFix.position_covariance_type`: only the diagonal is known.
const COVARIANCE_DIAGONAL: i32 = 2;
/// `LocationFix.position_covariance_type`: unknown.
const COVARIANCE_UNKNOWN: i32 = 0;

/// Unix time of a message: its `host_real_ns`.
pub fn timestamp(h: &Header) -> Timestamp {
    let ns = h.host_real_ns;
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn v3(v: [f64; 3]) -> Vector3 {
    Vector3 {
        x: v[0],
        y: v[1],
        z: v[2],
    }
}

fn quat(q: [f64; 4]) -> Quaternion {
    Quaternion {
        x: q[0],
        y: q[1],
        z: q[2],
        w: q[3],
    }
}

/// The fused pose in `map`.
pub fn pose_in_frame(p: &Pose) -> PoseInFrame {
    PoseInFrame {
        timestamp: Some(timestamp(&p.header)),
        frame_id: MAP.into(),
        pose: Some(FgPose {
            position: Some(v3(p.position_enu)),
            orientation: Some(quat(p.orientation)),
        }),
    }
}

/// The fused pose's motion and uncertainty as JSON, for plots: horizontal speed (m/s), yaw
/// rate (rad/s, CCW), 1-σ east/north (m) and yaw (rad) from the covariance, the mode's name.
pub fn motion(p: &Pose) -> serde_json::Value {
    let c = &p.pose_covariance;
    serde_json::json!({
        "speed_mps": p.velocity_enu[0].hypot(p.velocity_enu[1]),
        "yaw_rate_rps": p.angular_rate_body[2],
        "std_east_m": c[0][0].max(0.0).sqrt(),
        "std_north_m": c[1][1].max(0.0).sqrt(),
        "std_yaw_rad": c[5][5].max(0.0).sqrt(),
        "mode": trolley_msgs::PoseMode::from_u8(p.mode).name(),
        "flags": p.flags,
    })
}

/// The fused position as a fix, with the pose's position covariance (ENU, m², row-major: the
/// order `LocationFix` wants) and the heading (deg, clockwise from north).
pub fn pose_fix(p: &Pose) -> LocationFix {
    let c = &p.pose_covariance;
    let cov: Vec<f64> = (0..3).flat_map(|r| (0..3).map(move |k| c[r][k])).collect();
    LocationFix {
        timestamp: Some(timestamp(&p.header)),
        frame_id: BASE_LINK.into(),
        latitude: p.lat_deg,
        longitude: p.lon_deg,
        altitude: p.alt_m,
        position_covariance: cov,
        position_covariance_type: COVARIANCE_KNOWN,
        heading: Some(heading_deg(p.ypr[0])),
        velocity: Some(v3(p.velocity_enu)),
        color: Some(Color {
            r: 0.1,
            g: 0.5,
            b: 1.0,
            a: 1.0,
        }),
        metadata: Vec::new(),
    }
}

/// ENU yaw (rad, 0 = east, CCW) → compass heading (deg, 0 = north, CW), in [0, 360).
pub fn heading_deg(yaw: f64) -> f64 {
    (90.0 - yaw.to_degrees()).rem_euclid(360.0)
}

/// A sensor's fix: position (deg, deg, m) with a diagonal covariance from σ per axis (m) when
/// known.
struct SensorFix {
    frame: String,
    lla: [f64; 3],
    sigma: Option<[f64; 3]>,
    heading: Option<f64>,
    velocity: Option<[f64; 3]>,
    color: [f64; 3],
}

fn sensor_fix(h: &Header, f: SensorFix) -> LocationFix {
    let (cov, kind) = match f.sigma {
        Some(s) => (
            vec![
                s[0] * s[0],
                0.0,
                0.0,
                0.0,
                s[1] * s[1],
                0.0,
                0.0,
                0.0,
                s[2] * s[2],
            ],
            COVARIANCE_DIAGONAL,
        ),
        None => (vec![0.0; 9], COVARIANCE_UNKNOWN),
    };
    LocationFix {
        timestamp: Some(timestamp(h)),
        frame_id: f.frame,
        latitude: f.lla[0],
        longitude: f.lla[1],
        altitude: f.lla[2],
        position_covariance: cov,
        position_covariance_type: kind,
        heading: f.heading,
        velocity: f.velocity.map(v3),
        color: Some(Color {
            r: f.color[0],
            g: f.color[1],
            b: f.color[2],
            a: 1.0,
        }),
        metadata: Vec::new(),
    }
}

/// A raw GNSS fix, diagonal covariance from its σ (ENU); `None` without a position.
pub fn gnss_fix(g: &GnssFix) -> Option<LocationFix> {
    let h = &g.header;
    h.has(gnss_valid::POSITION).then(|| {
        sensor_fix(
            h,
            SensorFix {
                frame: format!("gnss_{}", if h.source == 2 { "b" } else { "a" }),
                lla: [g.lat_deg, g.lon_deg, g.alt_m],
                sigma: h
                    .has(gnss_valid::POSITION_STD)
                    .then_some(g.position_std_enu),
                heading: None,
                velocity: h.has(gnss_valid::VELOCITY).then_some(g.velocity_enu),
                color: [1.0, 0.6, 0.0],
            },
        )
    })
}

/// The VN-300's INS solution, covariance from its position σ; `None` without a position.
pub fn ins_fix(i: &InsSolution) -> Option<LocationFix> {
    let h = &i.header;
    h.has(ins_valid::POSITION).then(|| {
        sensor_fix(
            h,
            SensorFix {
                frame: "ins".into(),
                lla: [i.lat_deg, i.lon_deg, i.alt_m],
                sigma: h
                    .has(ins_valid::POSITION_STD)
                    .then_some([i.position_std; 3]),
                heading: h.has(ins_valid::ATTITUDE).then(|| heading_deg(i.ypr[0])),
                velocity: h.has(ins_valid::VELOCITY).then_some(i.velocity_enu),
                color: [0.9, 0.1, 0.1],
            },
        )
    })
}

/// `map → base_link` from the pose, then `base_link → mount` for each `(frame, lever arm m FLU)`.
pub fn transforms(p: &Pose, mounts: &[(String, [f64; 3])]) -> FrameTransforms {
    let ts = timestamp(&p.header);
    let mut transforms = vec![FrameTransform {
        timestamp: Some(ts),
        parent_frame_id: MAP.into(),
        child_frame_id: BASE_LINK.into(),
        translation: Some(v3(p.position_enu)),
        rotation: Some(quat(p.orientation)),
    }];
    transforms.extend(mounts.iter().map(|(frame, arm)| FrameTransform {
        timestamp: Some(ts),
        parent_frame_id: BASE_LINK.into(),
        child_frame_id: frame.clone(),
        translation: Some(v3(*arm)),
        rotation: Some(quat([0.0, 0.0, 0.0, 1.0])),
    }));
    FrameTransforms { transforms }
}

/// The cart's footprint in `base_link`: a box `length × width × height` m whose rear edge is
/// `rear_overhang` m behind the rear axle.
pub fn footprint(
    p: &Pose,
    length: f64,
    width: f64,
    height: f64,
    rear_overhang: f64,
) -> SceneUpdate {
    let cube = CubePrimitive {
        pose: Some(FgPose {
            position: Some(v3([length / 2.0 - rear_overhang, 0.0, height / 2.0])),
            orientation: Some(quat([0.0, 0.0, 0.0, 1.0])),
        }),
        size: Some(v3([length, width, height])),
        color: Some(Color {
            r: 0.2,
            g: 0.7,
            b: 0.3,
            a: 0.5,
        }),
    };
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(&p.header)),
            frame_id: BASE_LINK.into(),
            id: "cart".into(),
            frame_locked: true,
            cubes: vec![cube],
            ..SceneEntity::default()
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose() -> Pose {
        let mut p = Pose::default();
        p.header.host_real_ns = 1_700_000_000_250_000_000;
        p.position_enu = [1.0, 2.0, 0.5];
        p.orientation = [0.0, 0.0, 0.0, 1.0];
        p.ypr = [0.0, 0.0, 0.0];
        p.pose_covariance[0][0] = 0.04;
        p.pose_covariance[0][1] = 0.01;
        p.pose_covariance[1][0] = 0.01;
        p.pose_covariance[1][1] = 0.09;
        p.pose_covariance[2][2] = 100.0;
        p
    }

    #[test]
    fn timestamps_split_unix_ns() {
        let t = timestamp(&pose().header);
        assert_eq!((t.sec(), t.nsec()), (1_700_000_000, 250_000_000));
    }

    #[test]
    fn headings_are_compass_degrees() {
        assert!((heading_deg(0.0) - 90.0).abs() < 1e-12, "east");
        assert!(
            (heading_deg(std::f64::consts::FRAC_PI_2)).abs() < 1e-12,
            "north"
        );
        assert!(
            (heading_deg(std::f64::consts::PI) - 270.0).abs() < 1e-12,
            "west"
        );
        assert!(
            (heading_deg(-std::f64::consts::FRAC_PI_2) - 180.0).abs() < 1e-12,
            "south"
        );
    }

    #[test]
    fn the_fix_carries_the_enu_covariance_row_major() {
        let f = pose_fix(&pose());
        assert_eq!(
            f.position_covariance,
            [0.04, 0.01, 0.0, 0.01, 0.09, 0.0, 0.0, 0.0, 100.0]
        );
        assert_eq!(f.position_covariance_type, COVARIANCE_KNOWN);
    }

    #[test]
    fn transforms_chain_map_base_link_and_mounts() {
        let t = transforms(&pose(), &[("gnss_a".into(), [1.2, 0.3, 1.9])]);
        assert_eq!(t.transforms.len(), 2);
        assert_eq!(t.transforms[0].parent_frame_id, MAP);
        assert_eq!(t.transforms[0].child_frame_id, BASE_LINK);
        assert_eq!(t.transforms[1].parent_frame_id, BASE_LINK);
        assert_eq!(t.transforms[1].translation.as_ref().unwrap().x, 1.2);
    }

    #[test]
    fn fixes_need_a_position() {
        assert!(gnss_fix(&GnssFix::default()).is_none());
        assert!(ins_fix(&InsSolution::default()).is_none());
        let mut g = GnssFix::default();
        g.header.valid = gnss_valid::POSITION | gnss_valid::POSITION_STD;
        g.position_std_enu = [1.0, 2.0, 3.0];
        let f = gnss_fix(&g).unwrap();
        assert_eq!(f.position_covariance[4], 4.0);
        assert_eq!(f.position_covariance_type, COVARIANCE_DIAGONAL);
    }
}
