//! The drive as ROS 2 messages in CDR, for MCAP files of the `ros2` profile that play into a
//! ROS 2 stack (`ros2 bag play`, robot_localization): `nav_msgs/msg/Odometry`,
//! `sensor_msgs/msg/NavSatFix`, `sensor_msgs/msg/Imu`, `tf2_msgs/msg/TFMessage`.
//!
//! Frames follow REP-103/105: `map` is the ENU world (the datum's tangent plane), `base_link`
//! the cart's FLU reference point; the odometry's twist is in `base_link` (as
//! `nav_msgs/Odometry` defines it), its covariance rotated there with it. `[`Cdr`]` is the
//! encoder (XCDR1, little endian, 4-byte encapsulation header), I/O-free and unit-tested.

use crate::Mounts;
use crate::convert;
use crate::sink::Sink;
use foxglove::messages::{FrameTransform, LocationFix};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use std::sync::Arc;
use trolley_msgs::{GnssFix, ImuSample, InsSolution, Pose};

/// Topic names of the `ros2` profile.
pub mod topics {
    /// `nav_msgs/msg/Odometry`: the fused pose, `map` → `base_link`.
    pub const ODOM: &str = "/trolley/odom";
    /// `sensor_msgs/msg/NavSatFix`: the fused position with covariance.
    pub const FIX: &str = "/trolley/fix";
    /// `sensor_msgs/msg/NavSatFix`: raw GNSS fixes.
    pub const GNSS: &str = "/trolley/gnss";
    /// `sensor_msgs/msg/NavSatFix`: the VN-300's INS solution.
    pub const INS: &str = "/trolley/ins";
    /// `sensor_msgs/msg/Imu`: the IMU, frame `imu`, no orientation.
    pub const IMU: &str = "/trolley/imu";
    /// `tf2_msgs/msg/TFMessage`: `map` → `base_link`.
    pub const TF: &str = "/tf";
    /// `tf2_msgs/msg/TFMessage`: `base_link` → the sensors' mounts, once (transient local).
    pub const TF_STATIC: &str = "/tf_static";
}

/// A CDR (XCDR1, little-endian) message being encoded. Alignment is relative to the end of
/// the 4-byte encapsulation header, as ROS 2's serializer does it.
#[derive(Debug, Clone)]
pub struct Cdr {
    buf: Vec<u8>,
}

/// Encapsulation header: CDR_LE, options 0.
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

impl Default for Cdr {
    fn default() -> Self {
        Cdr {
            buf: CDR_LE.to_vec(),
        }
    }
}

impl Cdr {
    /// An empty message (the header only).
    pub fn new() -> Self {
        Self::default()
    }

    fn align(&mut self, n: usize) {
        let offset = self.buf.len() - CDR_LE.len();
        let pad = (n - offset % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// `uint8`.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    /// `int8`.
    pub fn i8(&mut self, v: i8) -> &mut Self {
        self.u8(v as u8)
    }

    /// `uint16`.
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `int32`.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `uint32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `float64`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A fixed-size `float64[N]` (no length prefix).
    pub fn f64s(&mut self, v: &[f64]) -> &mut Self {
        for x in v {
            self.f64(*x);
        }
        self
    }

    /// `string`: length with the terminating NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// The length of a sequence (`T[]`), before its elements.
    pub fn sequence(&mut self, len: usize) -> &mut Self {
        self.u32(len as u32)
    }

    /// The encoded message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }

    /// `builtin_interfaces/Time` of a Unix time in ns.
    pub fn time(&mut self, unix_ns: u64) -> &mut Self {
        let sec = i32::try_from(unix_ns / 1_000_000_000).unwrap_or(i32::MAX);
        self.i32(sec).u32((unix_ns % 1_000_000_000) as u32)
    }

    /// `std_msgs/Header`.
    pub fn header(&mut self, unix_ns: u64, frame_id: &str) -> &mut Self {
        self.time(unix_ns).string(frame_id)
    }

    /// `geometry_msgs/Vector3` or `Point`.
    pub fn vector3(&mut self, v: [f64; 3]) -> &mut Self {
        self.f64s(&v)
    }

    /// `geometry_msgs/Quaternion` (`[x, y, z, w]`).
    pub fn quaternion(&mut self, q: [f64; 4]) -> &mut Self {
        self.f64s(&q)
    }
}

/// Row-major 3×3 rotation of a unit quaternion `[x, y, z, w]` (body → world).
fn rotation(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [x, y, z, w] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// The twist of `p` in `base_link`: linear velocity rotated from ENU into the body, angular
/// rate as it is (body FLU), and the 6×6 covariance rotated with them (J C Jᵀ, J =
/// diag(Rᵀ, I)), row-major.
pub fn body_twist(p: &Pose) -> ([f64; 3], [f64; 3], [f64; 36]) {
    let r = rotation(p.orientation);
    let v = p.velocity_enu;
    let linear: [f64; 3] = std::array::from_fn(|i| (0..3).map(|k| r[k][i] * v[k]).sum());
    // J: 6×6 with Rᵀ in the top-left block and the identity in the bottom-right one.
    let j = |a: usize, b: usize| -> f64 {
        match (a < 3, b < 3) {
            (true, true) => r[b][a],
            (false, false) => f64::from(u8::from(a == b)),
            _ => 0.0,
        }
    };
    let c = &p.velocity_covariance;
    let mut out = [0.0; 36];
    for (ab, o) in out.iter_mut().enumerate() {
        let (a, b) = (ab / 6, ab % 6);
        *o = c
            .iter()
            .enumerate()
            .flat_map(|(k, row)| row.iter().enumerate().map(move |(l, x)| (k, l, *x)))
            .map(|(k, l, x)| j(a, k) * x * j(b, l))
            .sum();
    }
    (linear, p.angular_rate_body, out)
}

/// `nav_msgs/msg/Odometry` of the fused pose: `map` → `base_link`, pose covariance over (x, y,
/// z, roll, pitch, yaw) as the estimator gives it, twist in `base_link`.
pub fn odometry(p: &Pose) -> Vec<u8> {
    let mut c = Cdr::new();
    c.header(p.header.host_real_ns, convert::MAP)
        .string(convert::BASE_LINK)
        .vector3(p.position_enu)
        .quaternion(p.orientation);
    for row in &p.pose_covariance {
        c.f64s(row);
    }
    let (linear, angular, cov) = body_twist(p);
    c.vector3(linear).vector3(angular).f64s(&cov);
    c.finish()
}

/// `sensor_msgs/msg/NavSatFix` of a Foxglove fix (the same fields: ENU covariance, its type).
pub fn nav_sat_fix(f: &LocationFix) -> Vec<u8> {
    let ns = f.timestamp.map_or(0, |t| t.total_nanos());
    let mut cov = [0.0; 9];
    for (d, s) in cov.iter_mut().zip(&f.position_covariance) {
        *d = *s;
    }
    let mut c = Cdr::new();
    c.header(ns, &f.frame_id)
        // NavSatStatus: STATUS_FIX, SERVICE_GPS.
        .i8(0)
        .u16(1)
        .f64(f.latitude)
        .f64(f.longitude)
        .f64(f.altitude)
        .f64s(&cov)
        .u8(u8::try_from(f.position_covariance_type).unwrap_or(0));
    c.finish()
}

/// `sensor_msgs/msg/Imu` of an IMU sample, frame `imu`: rates and specific force in the
/// IMU's FLU frame, orientation unknown (covariance `[-1, 0, …]`), other covariances unknown
/// (zero).
pub fn imu(m: &ImuSample) -> Vec<u8> {
    let mut unknown = [0.0; 9];
    unknown[0] = -1.0;
    let mut c = Cdr::new();
    c.header(m.header.host_real_ns, "imu")
        .quaternion([0.0, 0.0, 0.0, 1.0])
        .f64s(&unknown)
        .vector3(m.gyro)
        .f64s(&[0.0; 9])
        .vector3(m.accel)
        .f64s(&[0.0; 9]);
    c.finish()
}

/// `tf2_msgs/msg/TFMessage` of Foxglove transforms.
pub fn tf_message(transforms: &[FrameTransform]) -> Vec<u8> {
    let mut c = Cdr::new();
    c.sequence(transforms.len());
    for t in transforms {
        let ns = t.timestamp.map_or(0, |t| t.total_nanos());
        let tr = t.translation.unwrap_or_default();
        let q = t.rotation.unwrap_or_default();
        c.header(ns, &t.parent_frame_id)
            .string(&t.child_frame_id)
            .vector3([tr.x, tr.y, tr.z])
            .quaternion([q.x, q.y, q.z, q.w]);
    }
    c.finish()
}

/// Separates the definitions of a `ros2msg` schema.
const SEPARATOR: &str =
    "================================================================================\n";

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";

/// A `ros2msg` schema: the type's definition, then each dependency's (`MSG: pkg/Type`).
fn definition(top: &str, deps: &[(&str, &str)]) -> String {
    let mut s = top.to_string();
    for (name, text) in deps {
        s.push_str(SEPARATOR);
        s.push_str(&format!("MSG: {name}\n"));
        s.push_str(text);
    }
    s
}

/// The schema of `name` (`nav_msgs/msg/Odometry`, …): `ros2msg` text.
pub fn schema(name: &str) -> Option<Schema> {
    let header = [
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
    ];
    let text = match name {
        "nav_msgs/msg/Odometry" => definition(
            "std_msgs/Header header\nstring child_frame_id\n\
             geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
            &[
                header[0],
                header[1],
                (
                    "geometry_msgs/PoseWithCovariance",
                    "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
                ),
                (
                    "geometry_msgs/Pose",
                    "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
                ),
                ("geometry_msgs/Point", VECTOR3),
                ("geometry_msgs/Quaternion", QUATERNION),
                (
                    "geometry_msgs/TwistWithCovariance",
                    "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
                ),
                (
                    "geometry_msgs/Twist",
                    "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
                ),
                ("geometry_msgs/Vector3", VECTOR3),
            ],
        ),
        "sensor_msgs/msg/NavSatFix" => definition(
            "std_msgs/Header header\nsensor_msgs/NavSatStatus status\nfloat64 latitude\n\
             float64 longitude\nfloat64 altitude\nfloat64[9] position_covariance\n\
             uint8 position_covariance_type\n",
            &[
                header[0],
                header[1],
                ("sensor_msgs/NavSatStatus", "int8 status\nuint16 service\n"),
            ],
        ),
        "sensor_msgs/msg/Imu" => definition(
            "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n\
             float64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\n\
             float64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\n\
             float64[9] linear_acceleration_covariance\n",
            &[
                header[0],
                header[1],
                ("geometry_msgs/Quaternion", QUATERNION),
                ("geometry_msgs/Vector3", VECTOR3),
            ],
        ),
        "tf2_msgs/msg/TFMessage" => definition(
            "geometry_msgs/TransformStamped[] transforms\n",
            &[
                (
                    "geometry_msgs/TransformStamped",
                    "std_msgs/Header header\nstring child_frame_id\n\
                     geometry_msgs/Transform transform\n",
                ),
                header[0],
                header[1],
                (
                    "geometry_msgs/Transform",
                    "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
                ),
                ("geometry_msgs/Vector3", VECTOR3),
                ("geometry_msgs/Quaternion", QUATERNION),
            ],
        ),
        _ => return None,
    };
    Some(Schema::new(name, "ros2msg", text.into_bytes()))
}

/// The QoS rosbag2 records for a latched topic (`/tf_static`): reliable, transient local.
const LATCHED_QOS: &str = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  \
deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    \
nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    \
nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n";

/// The `ros2` profile's channels in one Foxglove context.
pub struct Ros2Channels {
    mounts: Mounts,
    odom: Arc<RawChannel>,
    fix: Arc<RawChannel>,
    gnss: Arc<RawChannel>,
    ins: Arc<RawChannel>,
    imu: Arc<RawChannel>,
    tf: Arc<RawChannel>,
    tf_static: Arc<RawChannel>,
    static_sent: bool,
    /// Messages logged.
    pub logged: u64,
}

fn meta(unix_ns: u64) -> PartialMetadata {
    PartialMetadata {
        log_time: Some(unix_ns),
    }
}

impl Ros2Channels {
    /// The channels in `ctx`.
    pub fn new(ctx: &Arc<Context>, mounts: Mounts) -> Self {
        let channel = |topic: &str, ty: &str, qos: Option<&str>| {
            let mut b = ChannelBuilder::new(topic)
                .context(ctx)
                .message_encoding("cdr")
                .schema(schema(ty).expect("a known type"));
            if let Some(q) = qos {
                b = b.add_metadata("offered_qos_profiles", q);
            }
            b.build_raw().expect("a CDR channel with a schema")
        };
        Ros2Channels {
            mounts,
            odom: channel(topics::ODOM, "nav_msgs/msg/Odometry", None),
            fix: channel(topics::FIX, "sensor_msgs/msg/NavSatFix", None),
            gnss: channel(topics::GNSS, "sensor_msgs/msg/NavSatFix", None),
            ins: channel(topics::INS, "sensor_msgs/msg/NavSatFix", None),
            imu: channel(topics::IMU, "sensor_msgs/msg/Imu", None),
            tf: channel(topics::TF, "tf2_msgs/msg/TFMessage", None),
            tf_static: channel(
                topics::TF_STATIC,
                "tf2_msgs/msg/TFMessage",
                Some(LATCHED_QOS),
            ),
            static_sent: false,
            logged: 0,
        }
    }
}

impl Sink for Ros2Channels {
    fn pose(&mut self, p: &Pose) {
        let t = p.header.host_real_ns;
        self.odom.log_with_meta(&odometry(p), meta(t));
        self.fix
            .log_with_meta(&nav_sat_fix(&convert::pose_fix(p)), meta(t));
        let all = convert::transforms(p, &self.mounts.frames).transforms;
        let (dynamic, mounts) = all.split_at(1);
        self.tf.log_with_meta(&tf_message(dynamic), meta(t));
        if !self.static_sent {
            self.tf_static.log_with_meta(&tf_message(mounts), meta(t));
            self.static_sent = true;
        }
        self.logged += 1;
    }

    fn gnss(&mut self, g: &GnssFix) {
        if let Some(f) = convert::gnss_fix(g) {
            self.gnss
                .log_with_meta(&nav_sat_fix(&f), meta(g.header.host_real_ns));
            self.logged += 1;
        }
    }

    fn ins(&mut self, i: &InsSolution) {
        if let Some(f) = convert::ins_fix(i) {
            self.ins
                .log_with_meta(&nav_sat_fix(&f), meta(i.header.host_real_ns));
            self.logged += 1;
        }
    }

    fn imu(&mut self, m: &ImuSample) {
        self.imu.log_with_meta(&imu(m), meta(m.header.host_real_ns));
        self.logged += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_encapsulation_header() {
        let mut c = Cdr::new();
        c.u8(7).f64(1.0).string("ab").u16(3);
        let b = c.finish();
        assert_eq!(&b[..4], &CDR_LE);
        assert_eq!(b[4], 7);
        assert_eq!(&b[5..12], &[0; 7], "padding to 8 from the payload's start");
        assert_eq!(&b[12..20], &1.0f64.to_le_bytes());
        assert_eq!(
            &b[20..24],
            &3u32.to_le_bytes(),
            "string length with its NUL"
        );
        assert_eq!(&b[24..27], b"ab\0");
        assert_eq!(b[27], 0, "padding to 2");
        assert_eq!(&b[28..30], &3u16.to_le_bytes());
        assert_eq!(b.len(), 30);
    }

    #[test]
    fn a_header_is_time_then_frame() {
        let mut c = Cdr::new();
        c.header(1_700_000_000_250_000_000, "map");
        let b = c.finish();
        assert_eq!(&b[4..8], &1_700_000_000i32.to_le_bytes());
        assert_eq!(&b[8..12], &250_000_000u32.to_le_bytes());
        assert_eq!(&b[12..16], &4u32.to_le_bytes());
        assert_eq!(&b[16..20], b"map\0");
    }

    #[test]
    fn the_twist_is_in_the_body_frame() {
        // Heading north (yaw +90°): 2 m/s north is 2 m/s forward; east variance becomes
        // lateral variance.
        let h = std::f64::consts::FRAC_PI_4;
        let mut p = Pose {
            orientation: [0.0, 0.0, h.sin(), h.cos()],
            velocity_enu: [0.0, 2.0, 0.0],
            ..Pose::default()
        };
        p.velocity_covariance[0][0] = 4.0;
        p.velocity_covariance[1][1] = 1.0;
        p.velocity_covariance[5][5] = 0.5;
        let (v, _, cov) = body_twist(&p);
        assert!((v[0] - 2.0).abs() < 1e-12 && v[1].abs() < 1e-12, "{v:?}");
        assert!((cov[0] - 1.0).abs() < 1e-12, "forward variance from north");
        assert!((cov[7] - 4.0).abs() < 1e-12, "lateral variance from east");
        assert!((cov[35] - 0.5).abs() < 1e-12, "yaw rate untouched");
    }

    #[test]
    fn every_type_has_a_schema() {
        for t in [
            "nav_msgs/msg/Odometry",
            "sensor_msgs/msg/NavSatFix",
            "sensor_msgs/msg/Imu",
            "tf2_msgs/msg/TFMessage",
        ] {
            let s = schema(t).unwrap();
            assert_eq!(s.encoding, "ros2msg");
        }
        assert!(schema("std_msgs/msg/String").is_none());
    }

    #[test]
    fn odometry_has_the_size_of_its_fields() {
        let b = odometry(&Pose::default());
        // header: 8 (time) + 4 + 4 ("map\0"); child: 4 + 10 ("base_link\0"), padded to 8;
        // then 7 + 36 + 6 + 36 float64.
        let after_strings = 4 + 8 + 8 + 4 + 10;
        let aligned = after_strings + (8 - (after_strings - 4) % 8) % 8;
        assert_eq!(b.len(), aligned + 8 * (7 + 36 + 6 + 36));
    }
}
