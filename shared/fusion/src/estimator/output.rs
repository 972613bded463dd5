//! The pose the estimator publishes: the filter's state predicted to the requested time at the
//! output point, the mode, the flags and the times and sequence numbers of the inputs it rests
//! on.

use super::engine::Engine;
use trolley_msgs::{Nanos, Pose, Source, pose_flags};

impl Engine {
    /// The pose predicted to `t` ns (the newest input's time when `t` is older). `None` before
    /// initialisation.
    pub(super) fn pose_at(&self, t: Nanos) -> Option<Pose> {
        let filter = self.core.filter.as_ref()?.model();
        let datum = self.core.datum?;
        let dt = t
            .since(self.core.t)
            .secs()
            .min(self.params.cfg.timing.max_dt_s);
        let now = t.max(self.core.t);
        let mut pose = filter.pose(&self.ctx(now), dt, &datum);
        pose.mode = self.core.mode as u8;
        pose.header.sensor_time_ns = now.ns();
        self.mark(&mut pose, t);
        pose.flags |= filter.pose_flags();
        Some(pose)
    }

    /// Flags, input times and sequence numbers of a pose at `t`.
    fn mark(&self, pose: &mut Pose, t: Nanos) {
        let mut flags = 0;
        if self.core.stationary.is_stationary() {
            flags |= pose_flags::STATIONARY;
        }
        if self.core.last_gnss_rejected {
            flags |= pose_flags::GNSS_REJECTED;
        }
        if self.core.last_ins_rejected {
            flags |= pose_flags::INS_REJECTED;
        }
        let tt = t.max(self.core.t);
        for (src, bit) in [
            (Source::Imu, pose_flags::IMU_TIMEOUT),
            (Source::Gnss, pose_flags::GNSS_TIMEOUT),
            (Source::Ins, pose_flags::INS_TIMEOUT),
            (Source::Vehicle, pose_flags::VEHICLE_TIMEOUT),
        ] {
            if !self.fresh(src, tt) {
                flags |= bit;
            }
        }
        if self
            .core
            .last_reanchor
            .is_some_and(|r| tt.since(r) < Nanos::SECOND)
        {
            flags |= pose_flags::REANCHORED;
        }
        pose.flags = flags;
        for src in Source::ALL {
            // The receipt stamp of the newest input fused (its placed instant only when the
            // newest fused is not the newest received: a late one replayed in order).
            let (seq, receipt) = self.observed.last_receipt[src];
            let i = src.index();
            pose.input_host_mono_ns[i] = if seq == self.core.last_seq[src] {
                receipt
            } else {
                self.core.last_host[src]
            };
            pose.input_seq[i] = self.core.last_seq[src];
        }
    }
}
