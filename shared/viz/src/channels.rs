//! The channel table (`docs/interfaces.md#7-foxglove-channels`), in one Foxglove context:
//! whatever sinks the context has — a WebSocket server, an MCAP writer, both — get the same
//! topics.

use crate::convert;
use foxglove::messages::{FrameTransform, LocationFix, PoseInFrame, SceneUpdate};
use foxglove::{Channel, ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use std::collections::HashMap;
use std::sync::Arc;
use trolley_msgs::{GnssFix, Health, InsSolution, Pose, VehicleState, text_from_bytes};

/// Topic names (the contract; more may follow).
pub mod topics {
    /// `foxglove.PoseInFrame`, frame `map`.
    pub const POSE: &str = "/trolley/pose";
    /// `foxglove.LocationFix`: the fused position with covariance.
    pub const FIX: &str = "/trolley/fix";
    /// `foxglove.LocationFix`: raw GNSS fixes (both antennas).
    pub const GNSS: &str = "/trolley/gnss";
    /// `foxglove.LocationFix`: the VN-300's INS solution.
    pub const INS: &str = "/trolley/ins";
    /// `foxglove.FrameTransform`: `map → base_link`, `base_link → mounts`.
    pub const TF: &str = "/tf";
    /// `foxglove.SceneUpdate`: the cart's footprint in `base_link`.
    pub const FOOTPRINT: &str = "/trolley/footprint";
    /// JSON: the PacMOD vehicle state.
    pub const VEHICLE: &str = "/trolley/vehicle";
    /// JSON: the fused pose's speed, yaw rate, 1-σ and mode, for plots.
    pub const MOTION: &str = "/trolley/motion";
    /// JSON: `/trolley/health/<process>`.
    pub fn health(process: &str) -> String {
        format!("/trolley/health/{process}")
    }
}

/// What is drawn around the pose: the sensors' mounts (frame, lever arm m FLU from the rear
/// axle) and the cart's box (m).
#[derive(Debug, Clone, PartialEq)]
pub struct Mounts {
    /// `(frame, [x, y, z])` children of `base_link`.
    pub frames: Vec<(String, [f64; 3])>,
    /// Footprint length, width, height, and how far it reaches behind the rear axle, m.
    pub footprint: [f64; 4],
}

impl Mounts {
    /// The mounts of an estimator configuration's lever arms, with the default footprint.
    pub fn of(cfg: &trolley_fusion::FusionConfig) -> Self {
        Mounts {
            frames: cfg
                .mounts()
                .iter()
                .map(|(f, xyz)| (f.to_string(), *xyz))
                .collect(),
            ..Mounts::default()
        }
    }
}

impl Default for Mounts {
    /// A six-seat golf cart: 3.6 × 1.4 × 1.9 m, 0.6 m behind the rear axle.
    fn default() -> Self {
        Mounts {
            frames: Vec::new(),
            footprint: [3.6, 1.4, 1.9, 0.6],
        }
    }
}

/// A permissive JSON Schema for the JSON channels (object with the message's fields).
fn json_schema(title: &str) -> Schema {
    let schema = serde_json::json!({"title": title, "type": "object"});
    Schema::new(
        title,
        "jsonschema",
        serde_json::to_vec(&schema).unwrap_or_default(),
    )
}

/// Every channel; log a message with the method of its type.
pub struct Channels {
    ctx: Arc<Context>,
    mounts: Mounts,
    pose: Channel<PoseInFrame>,
    fix: Channel<LocationFix>,
    gnss: Channel<LocationFix>,
    ins: Channel<LocationFix>,
    tf: Channel<FrameTransform>,
    footprint: Channel<SceneUpdate>,
    vehicle: Arc<RawChannel>,
    motion: Arc<RawChannel>,
    health: HashMap<String, Arc<RawChannel>>,
    last_footprint_ns: Option<u64>,
    /// Messages logged, per call (`pose` counts once).
    pub logged: u64,
}

fn meta(real_ns: u64) -> PartialMetadata {
    PartialMetadata {
        log_time: Some(real_ns),
    }
}

impl Channels {
    /// The channels in `ctx`.
    pub fn new(ctx: &Arc<Context>, mounts: Mounts) -> Self {
        let typed = |topic: &str| ChannelBuilder::new(topic).context(ctx);
        let json = |topic: &str, title: &str| {
            ChannelBuilder::new(topic)
                .context(ctx)
                .message_encoding("json")
                .schema(json_schema(title))
                .build_raw()
                .expect("a JSON channel with a schema")
        };
        Channels {
            ctx: ctx.clone(),
            mounts,
            pose: typed(topics::POSE).build(),
            fix: typed(topics::FIX).build(),
            gnss: typed(topics::GNSS).build(),
            ins: typed(topics::INS).build(),
            tf: typed(topics::TF).build(),
            footprint: typed(topics::FOOTPRINT).build(),
            vehicle: json(topics::VEHICLE, "trolley.VehicleState"),
            motion: json(topics::MOTION, "trolley.Motion"),
            health: HashMap::new(),
            last_footprint_ns: None,
            logged: 0,
        }
    }

    /// The fused pose: `/trolley/pose`, `/trolley/fix`, `/tf`, and the footprint once a second
    /// (it is frame-locked to `base_link`).
    /// A message is built only for a channel that has a sink (a subscribed client, a file).
    pub fn pose(&mut self, p: &Pose) {
        let m = || meta(p.header.host_real_ns);
        if self.pose.has_sinks() {
            self.pose.log_with_meta(&convert::pose_in_frame(p), m());
        }
        if self.fix.has_sinks() {
            self.fix.log_with_meta(&convert::pose_fix(p), m());
        }
        if self.tf.has_sinks() {
            for t in convert::transforms(p, &self.mounts.frames).transforms {
                self.tf.log_with_meta(&t, m());
            }
        }
        if self.motion.has_sinks()
            && let Ok(bytes) = serde_json::to_vec(&convert::motion(p))
        {
            self.motion.log_with_meta(&bytes, m());
        }
        let due = self
            .last_footprint_ns
            .is_none_or(|t| p.header.host_real_ns.saturating_sub(t) >= 1_000_000_000);
        if due && self.footprint.has_sinks() {
            let [l, w, h, rear] = self.mounts.footprint;
            self.footprint
                .log_with_meta(&convert::footprint(p, l, w, h, rear), m());
            self.last_footprint_ns = Some(p.header.host_real_ns);
        }
        self.logged += 1;
    }

    /// A raw GNSS fix (skipped without a position).
    pub fn gnss(&mut self, g: &GnssFix) {
        if !self.gnss.has_sinks() {
            return;
        }
        if let Some(f) = convert::gnss_fix(g) {
            self.gnss.log_with_meta(&f, meta(g.header.host_real_ns));
            self.logged += 1;
        }
    }

    /// An INS solution (skipped without a position).
    pub fn ins(&mut self, i: &InsSolution) {
        if !self.ins.has_sinks() {
            return;
        }
        if let Some(f) = convert::ins_fix(i) {
            self.ins.log_with_meta(&f, meta(i.header.host_real_ns));
            self.logged += 1;
        }
    }

    /// A vehicle state, as JSON.
    pub fn vehicle(&mut self, v: &VehicleState) {
        if !self.vehicle.has_sinks() {
            return;
        }
        if let Ok(bytes) = serde_json::to_vec(v) {
            self.vehicle
                .log_with_meta(&bytes, meta(v.header.host_real_ns));
            self.logged += 1;
        }
    }

    /// A health report, as JSON on `/trolley/health/<process>`.
    pub fn health(&mut self, h: &Health) {
        let process = text_from_bytes(&h.process).to_string();
        let ctx = &self.ctx;
        let channel = self.health.entry(process.clone()).or_insert_with(|| {
            ChannelBuilder::new(topics::health(&process))
                .context(ctx)
                .message_encoding("json")
                .schema(json_schema("trolley.Health"))
                .build_raw()
                .expect("a JSON channel with a schema")
        });
        if let Ok(bytes) = serde_json::to_vec(h) {
            channel.log_with_meta(&bytes, meta(h.header.host_real_ns));
            self.logged += 1;
        }
    }
}
