//! The VN-300's clock on the host's: every IMU, INS and GNSS message carries the sensor's own
//! time (TimeStartup, ns since power-up) beside its receipt time, and the transport (USB
//! serial adapters, a loaded computer) delays packets by a varying amount, in bursts. The
//! smallest receipt − sensor difference over the last [`SensorClock::WINDOW_NS`] of sensor time
//! is the offset of the two clocks plus the transport's least delay (its lower envelope); a
//! message is then placed at its sensor time plus that offset — its own instant, whatever the
//! delay. The window slides, so a drift between the clocks is followed (lagging by at most the
//! window times the drift: 1 ms at 100 ppm). The clock re-locks after a sensor reset (its time
//! going backwards) or a time jump (the offset off by more than [`SensorClock::JUMP_NS`] for
//! [`SensorClock::JUMP_CONFIRM_NS`]).
//!
//! The estimate depends only on the messages with sensor times up to the current one, so a
//! live run (receipt order) and a replay (ordered by time of validity) map every message alike.

use std::collections::VecDeque;
use trolley_msgs::Input;

/// Receipt − sensor time, lower envelope over a sliding window of sensor time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SensorClock {
    /// (sensor time, receipt − sensor) with increasing offsets: the window's minimum first.
    window: VecDeque<(u64, i64)>,
    /// The newest sensor time seen, ns.
    last_sensor: Option<u64>,
    /// Since when (sensor time) the offset has been far above the envelope.
    far_since: Option<u64>,
    /// Re-locks so far (resets and time jumps).
    pub relocks: u64,
    /// Messages whose receipt stamp was far off the clock's (placed by their sensor time).
    pub outliers: u64,
    /// The newest message's delay beyond the envelope (the transport's jitter), ns.
    pub jitter_ns: u64,
}

impl SensorClock {
    /// Messages up to this much older (sensor time) than the newest are reordered, not a
    /// reboot, ns.
    pub const REORDER_NS: u64 = 2_000_000_000;
    /// The window of sensor time over which the least delay is taken, ns.
    pub const WINDOW_NS: u64 = 10_000_000_000;
    /// An offset this far from the envelope (more than any transport delay) is a time jump,
    /// ns.
    pub const JUMP_NS: i64 = 250_000_000;
    /// … once it has lasted this long (sensor time), ns.
    pub const JUMP_CONFIRM_NS: u64 = 1_000_000_000;

    /// `input` with its receipt stamps moved to its sensor instant (VN-300 messages — IMU, INS,
    /// GNSS — with a sensor time, when `enabled`: `sensor_clock`); others unchanged.
    pub fn place(&mut self, enabled: bool, input: &Input) -> Input {
        let mut out = *input;
        let from_vn300 = matches!(input, Input::Imu(_) | Input::Ins(_) | Input::Gnss(_));
        let h = out.header_mut();
        if enabled && from_vn300 && h.sensor_time_ns != 0 {
            let mapped = self.map(h.sensor_time_ns, h.host_mono_ns);
            let shift = mapped as i128 - h.host_mono_ns as i128;
            h.host_mono_ns = mapped;
            h.host_real_ns = (h.host_real_ns as i128 + shift).clamp(0, u64::MAX as i128) as u64;
        }
        out
    }

    /// The offset now (receipt − sensor, ns), once a message was seen.
    pub fn offset_ns(&self) -> Option<i64> {
        self.window.front().map(|w| w.1)
    }

    /// Takes a message with sensor time `sensor` and receipt time `receipt` (ns) and returns its
    /// instant on the receipt clock: the sensor time plus the envelope, never after the receipt
    /// (unless the receipt stamp itself is the fault).
    pub fn map(&mut self, sensor: u64, receipt: u64) -> u64 {
        let offset = receipt as i64 - sensor as i64;
        // The topics of one VN-300 reach the estimator slightly out of order: only a time far
        // back is a reboot.
        let reset = self
            .last_sensor
            .is_some_and(|l| sensor + Self::REORDER_NS < l);
        // An offset far from the envelope is a time jump once it lasts; until then the
        // message's receipt stamp is the fault, and its sensor time places it.
        let mut jumped = false;
        if let (false, Some(o)) = (reset, self.offset_ns()) {
            if (offset - o).abs() > Self::JUMP_NS {
                let since = *self.far_since.get_or_insert(sensor);
                if sensor.saturating_sub(since) < Self::JUMP_CONFIRM_NS {
                    self.outliers += 1;
                    return (sensor as i64 + o).max(0) as u64;
                }
                jumped = true;
            } else {
                self.far_since = None;
            }
        }
        if reset || jumped {
            self.window.clear();
            self.far_since = None;
            self.relocks += 1;
        }
        self.last_sensor = Some(match self.last_sensor {
            Some(l) if !(reset || jumped) => l.max(sensor),
            _ => sensor,
        });
        let newest = self.last_sensor.unwrap_or(sensor);
        if sensor == newest {
            while self.window.back().is_some_and(|w| w.1 >= offset) {
                self.window.pop_back();
            }
            self.window.push_back((sensor, offset));
        } else if self.window.front().is_none_or(|w| offset < w.1) {
            // A reordered message that arrived with less delay than any in the window.
            self.window.clear();
            self.window.push_back((newest, offset));
        }
        while self
            .window
            .front()
            .is_some_and(|w| newest.saturating_sub(w.0) > Self::WINDOW_NS)
        {
            self.window.pop_front();
        }
        let envelope = self.offset_ns().unwrap_or(offset);
        let mapped = (sensor as i64 + envelope).clamp(0, receipt as i64) as u64;
        self.jitter_ns = receipt.saturating_sub(mapped);
        mapped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic delay of 1–30 ms for message `k` (splitmix64 of `k`).
    pub(crate) fn delay(k: u64) -> u64 {
        let mut x = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
        x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        x ^= x >> 31;
        1_000_000 + x % 29_000_000
    }

    #[test]
    fn jittered_receipts_map_to_the_sensor_instants() {
        let mut c = SensorClock::default();
        let mut last_receipt = 0;
        let base = 5_000_000_000_000u64;
        for k in 0..10_000u64 {
            let sensor = k * 10_000_000; // 100 Hz
            // FIFO: a packet never arrives before the one sent before it.
            let receipt = (base + sensor + delay(k)).max(last_receipt);
            last_receipt = receipt;
            let mapped = c.map(sensor, receipt);
            // Once a window is full: within 2 ms of the instant (the least delay is 1 ms).
            if k > 1000 {
                let err = mapped as i64 - (base + sensor) as i64;
                assert!((0..=2_000_000).contains(&err), "k {k}: {err} ns");
            }
        }
        assert_eq!(c.relocks, 0);
    }

    #[test]
    fn messages_reordered_between_topics_do_not_relock() {
        let mut c = SensorClock::default();
        for k in 0..1000u64 {
            let sensor = k * 10_000_000;
            c.map(sensor, 7_000_000_000 + sensor + 2_000_000);
            // A GNSS message of 0.2 s ago, read late from its topic.
            if k % 20 == 0 && k > 20 {
                let old = sensor - 200_000_000;
                let m = c.map(old, 7_000_000_000 + old + 2_000_000);
                assert_eq!(m, 7_000_000_000 + old + 2_000_000);
            }
        }
        assert_eq!(c.relocks, 0);
    }

    #[test]
    fn a_receipt_stamp_far_off_is_placed_by_its_sensor_time() {
        let mut c = SensorClock::default();
        let base = 3_000_000_000u64;
        for k in 0..2000u64 {
            let sensor = k * 10_000_000;
            let receipt = match k {
                700 => base + sensor + 3_600_000_000_000,
                900 => base + sensor - 1_000_000_000,
                _ => base + sensor + 2_000_000,
            };
            let m = c.map(sensor, receipt);
            if k > 10 {
                assert_eq!(m, base + sensor + 2_000_000, "k {k}");
            }
        }
        assert_eq!((c.relocks, c.outliers), (0, 2));
    }

    #[test]
    fn a_drifting_clock_is_followed() {
        let mut c = SensorClock::default();
        for k in 0..60_000u64 {
            let sensor = k * 10_000_000;
            // The host clock runs 100 ppm fast: 6 ms over the 600 s.
            let truth = 1_000_000_000 + sensor + sensor / 10_000;
            let mapped = c.map(sensor, truth + delay(k));
            if k > 2000 {
                let err = mapped as i64 - truth as i64;
                assert!(err.abs() < 2_200_000, "k {k}: {err} ns");
            }
        }
    }

    #[test]
    fn a_sensor_reset_and_a_time_jump_relock() {
        let mut c = SensorClock::default();
        let mut receipt = 0;
        for k in 0..3000u64 {
            receipt = 9_000_000_000 + k * 10_000_000 + delay(k);
            c.map(k * 10_000_000, receipt);
        }
        // The VN-300 reboots: its time starts again near zero.
        let sensor = 50_000_000;
        let mapped = c.map(sensor, receipt + 60_000_000);
        assert_eq!(c.relocks, 1);
        assert_eq!(
            mapped,
            receipt + 60_000_000,
            "the first message after: its receipt"
        );
        for k in 1..500u64 {
            let m = c.map(
                sensor + k * 10_000_000,
                receipt + 60_000_000 + k * 10_000_000,
            );
            assert!(m <= receipt + 60_000_000 + k * 10_000_000);
        }
        // The host's clock jumps 5 s ahead for good: re-locked after a second.
        let before = c.relocks;
        let s0 = sensor + 500 * 10_000_000;
        let r0 = receipt + 60_000_000 + 500 * 10_000_000 + 5_000_000_000;
        for k in 0..300u64 {
            c.map(s0 + k * 10_000_000, r0 + k * 10_000_000 + delay(k));
        }
        assert_eq!(c.relocks, before + 1);
        let m = c.map(s0 + 300 * 10_000_000, r0 + 300 * 10_000_000 + 20_000_000);
        assert!(m + 25_000_000 >= r0 + 300 * 10_000_000, "on the new offset");
    }
}
