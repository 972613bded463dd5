//! The PacMOD driver core: CAN frames with their receive times in, `VehicleState` updates and
//! counters out — protocol detection (frames are held until the generation is known), decoding,
//! folding into the vehicle view, one publication per CAN burst, staleness. No I/O and no
//! clock: times come with the frames.

use std::collections::BTreeMap;
use trolley_capture::candump::CanFrame;
use trolley_msgs::{Header, VehicleState, vehicle_flags};
use trolley_pacmod_proto::vehicle::{BurstCoalescer, Gear, Vehicle, VehicleConfig, signal};
use trolley_pacmod_proto::{DecodeError, Detection, Detector, Profile, decode};

/// A received frame with its receive times.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Received {
    /// Receive time, µs since the epoch (kernel timestamp for SocketCAN, log time for replays).
    pub t_us: i64,
    /// Host CLOCK_MONOTONIC at the read, ns (0 when replaying offline).
    pub mono_ns: u64,
    /// The frame.
    pub frame: CanFrame,
}

/// Frames held while the protocol is undecided; beyond that, the oldest are dropped.
const MAX_PENDING: usize = 4096;
/// Decide on the best guess after this long without a decision, µs.
const DETECTION_TIMEOUT_US: i64 = 2_000_000;

/// CAN error class bit: bus off (linux/can/error.h CAN_ERR_BUSOFF).
pub const CAN_ERR_BUSOFF: u32 = 0x0000_0040;

/// Counters for health.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Frames read (data and error frames).
    pub frames: u64,
    /// Report frames decoded.
    pub decoded: u64,
    /// Frames shorter than their message's minimum length.
    pub malformed: u64,
    /// Frames with ids the profile does not know (or without a layout), remote and extended frames.
    pub unknown: u64,
    /// Command frames of the autonomy computer (recognised, skipped).
    pub commands: u64,
    /// Error frames.
    pub bus_errors: u64,
    /// Error frames that say bus-off.
    pub bus_off: u64,
    /// Frames dropped while the protocol was undecided (buffer full).
    pub dropped_undecided: u64,
    /// VehicleState messages produced.
    pub updates: u64,
}

/// The driver core.
pub struct Core {
    profile: Option<Profile>,
    detector: Detector,
    first_us: Option<i64>,
    pending: Vec<Received>,
    vehicle: Vehicle,
    coalescer: BurstCoalescer,
    counters: Counters,
    per_id: BTreeMap<u16, u64>,
    last_t_us: i64,
    last_mono_ns: u64,
    bus_error_active: bool,
    wheel_radius_m: f64,
}

impl Core {
    /// A core with a fixed `profile`, or `None` to detect it.
    pub fn new(profile: Option<Profile>, vehicle: VehicleConfig, burst_gap_us: i64) -> Self {
        Core {
            profile,
            detector: Detector::new(),
            first_us: None,
            pending: Vec::new(),
            wheel_radius_m: vehicle.wheel_radius_m,
            vehicle: Vehicle::new(vehicle),
            coalescer: BurstCoalescer::new(burst_gap_us),
            counters: Counters::default(),
            per_id: BTreeMap::new(),
            last_t_us: 0,
            last_mono_ns: 0,
            bus_error_active: false,
        }
    }

    /// The profile in use, once known.
    pub fn profile(&self) -> Option<Profile> {
        self.profile
    }

    /// Counters so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Frames per id so far.
    pub fn per_id(&self) -> &BTreeMap<u16, u64> {
        &self.per_id
    }

    /// Stale signals as of `now_us` (bits of `vehicle_signal`).
    pub fn stale_mask(&self, now_us: i64) -> u32 {
        self.vehicle.stale_mask(now_us)
    }

    /// Marks the bus as failing (interface down, bus-off) or healthy again.
    pub fn set_bus_error(&mut self, active: bool) {
        self.bus_error_active = active;
    }

    /// Handles one frame; appends the states to publish to `out`. Returns true when this frame
    /// decided the protocol (the caller may narrow its filters).
    pub fn on_frame(&mut self, rx: Received, out: &mut Vec<VehicleState>) -> bool {
        self.counters.frames += 1;
        if rx.frame.error {
            self.counters.bus_errors += 1;
            if rx.frame.id & CAN_ERR_BUSOFF != 0 {
                self.counters.bus_off += 1;
                self.bus_error_active = true;
            }
            return false;
        }
        if rx.frame.extended || rx.frame.remote {
            self.counters.unknown += 1;
            return false;
        }
        *self.per_id.entry(rx.frame.id as u16).or_default() += 1;
        if self.profile.is_some() {
            self.process(rx, out);
            return false;
        }
        // Undecided: hold the frame, feed the detector.
        let first = *self.first_us.get_or_insert(rx.t_us);
        let mut decision = self
            .detector
            .observe(rx.t_us, rx.frame.id as u16, rx.frame.len);
        if decision == Detection::Undecided && rx.t_us - first > DETECTION_TIMEOUT_US {
            decision = self
                .detector
                .best_guess()
                .map_or(Detection::Undecided, Detection::Decided);
        }
        if self.pending.len() == MAX_PENDING {
            self.pending.remove(0);
            self.counters.dropped_undecided += 1;
        }
        self.pending.push(rx);
        match decision {
            Detection::Decided(p) => {
                self.profile = Some(p);
                for rx in std::mem::take(&mut self.pending) {
                    self.process(rx, out);
                }
                true
            }
            Detection::Undecided => false,
        }
    }

    fn process(&mut self, rx: Received, out: &mut Vec<VehicleState>) {
        let profile = self.profile.expect("decided");
        if self.coalescer.before_frame(rx.t_us) {
            out.push(self.state());
        }
        match decode(profile, rx.frame.id as u16, rx.frame.payload()) {
            Ok(report) => {
                self.counters.decoded += 1;
                self.bus_error_active = false;
                if self
                    .vehicle
                    .apply(rx.t_us, profile.protocol(), &report)
                    .is_some()
                {
                    self.last_t_us = rx.t_us;
                    self.last_mono_ns = rx.mono_ns;
                    self.coalescer.updated(rx.t_us);
                }
            }
            Err(DecodeError::TooShort { .. }) => self.counters.malformed += 1,
            Err(DecodeError::Command(_)) => self.counters.commands += 1,
            Err(DecodeError::UnknownId(_) | DecodeError::NoLayout(_)) => self.counters.unknown += 1,
        }
    }

    /// No frame arrived: publishes the pending burst once the gap has passed.
    pub fn on_idle(&mut self, now_us: i64, out: &mut Vec<VehicleState>) {
        if self.coalescer.idle(now_us) {
            out.push(self.state());
        }
    }

    /// Publishes what is pending now (end of a replay); frames still held for an undecided
    /// protocol are dropped and counted (`dropped_undecided`).
    pub fn flush(&mut self, out: &mut Vec<VehicleState>) {
        if self.profile.is_none() {
            self.counters.dropped_undecided += self.pending.len() as u64;
            self.pending.clear();
        }
        if self.coalescer.idle(i64::MAX) {
            out.push(self.state());
        }
    }

    /// The current state as a message (`header.seq` is set by the publisher).
    pub fn state(&mut self) -> VehicleState {
        self.counters.updates += 1;
        let v = self.vehicle.view();
        let stale = self.vehicle.stale_mask(self.last_t_us);
        let gear = match v.gear {
            Gear::Park => trolley_msgs::Gear::Park,
            Gear::Reverse => trolley_msgs::Gear::Reverse,
            Gear::Neutral => trolley_msgs::Gear::Neutral,
            Gear::Forward => trolley_msgs::Gear::Forward,
            Gear::Low => trolley_msgs::Gear::Low,
            Gear::Unknown => trolley_msgs::Gear::Unknown,
        };
        // The gear signs an unsigned speed while its report is fresh.
        let shift_fresh =
            v.signal_time_us[signal::SHIFT].is_some() && stale & (1 << signal::SHIFT) == 0;
        let (speed_mps, sign_from_gear) = if shift_fresh {
            gear.sign_speed(v.speed_mps)
        } else {
            (v.speed_mps, false)
        };
        let mut s = VehicleState {
            header: Header {
                sensor_time_ns: crate::ns_from_us(self.last_t_us),
                host_mono_ns: self.last_mono_ns,
                host_real_ns: crate::ns_from_us(self.last_t_us),
                valid: self.vehicle.seen_mask(),
                ..Header::default()
            },
            steering_wheel_manual_rad: v.steering_wheel_manual_rad,
            steering_wheel_commanded_rad: v.steering_wheel_commanded_rad,
            steering_wheel_output_rad: v.steering_wheel_output_rad,
            road_wheel_angle_rad: v.road_wheel_angle_rad,
            speed_mps,
            wheel_speed_mps: v.wheel_speed_rps.map(|w| w * self.wheel_radius_m),
            brake: v.brake,
            accelerator: v.accelerator,
            yaw_rate_rps: v.yaw_rate_rps,
            stale,
            gear: gear as u8,
            protocol: match v.protocol {
                Some(trolley_pacmod_proto::Protocol::Pacmod2) => 2,
                Some(trolley_pacmod_proto::Protocol::Pacmod3) => 3,
                None => 0,
            },
            ..VehicleState::default()
        };
        for (i, t) in v.signal_time_us.iter().enumerate() {
            s.signal_time_ns[i] = t.map_or(0, crate::ns_from_us);
        }
        let mut f = 0;
        if v.enabled {
            f |= vehicle_flags::ENABLED;
        }
        if v.override_active {
            f |= vehicle_flags::OVERRIDE;
        }
        if v.fault {
            f |= vehicle_flags::FAULT;
        }
        if v.timeout {
            f |= vehicle_flags::COMMAND_TIMEOUT;
        }
        if v.speed_valid {
            f |= vehicle_flags::SPEED_VALID;
        }
        if self.bus_error_active {
            f |= vehicle_flags::BUS_ERROR;
        }
        if sign_from_gear {
            f |= vehicle_flags::SPEED_SIGN_FROM_GEAR;
        }
        s.flags = f;
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trolley_capture::candump::CanFrame;

    fn rx(t_us: i64, id: u32, data: &[u8]) -> Received {
        Received {
            t_us,
            mono_ns: 0,
            frame: CanFrame::new(id, data),
        }
    }

    #[test]
    fn detection_holds_frames_then_decodes_them_all() {
        let mut c = Core::new(None, VehicleConfig::default(), 5_000);
        let mut out = Vec::new();
        assert!(!c.on_frame(
            rx(0, 0x22C, &[0x01, 0xFB, 0x2E, 0x09, 0xC4, 0x09, 0xC2, 0x00]),
            &mut out
        ));
        assert!(
            c.on_frame(rx(600, 0x400, &[0x01, 0xBF, 0x01]), &mut out),
            "the speed report decides 12.x"
        );
        assert_eq!(c.profile(), Some(Profile::Pacmod3V12_3_0));
        assert!(out.is_empty(), "one burst, not yet over");
        c.on_idle(10_000, &mut out);
        assert_eq!(out.len(), 1);
        let s = out[0];
        assert_eq!(
            (s.steering_wheel_manual_rad, s.speed_mps, s.protocol),
            (-1.234, 4.47, 3)
        );
        assert!(s.flags & vehicle_flags::SPEED_VALID != 0);
        assert_eq!(s.header.valid, 0b11);
    }

    #[test]
    fn the_shift_report_signs_an_unsigned_speed_while_it_is_fresh() {
        let p = Profile::Pacmod2V2_0_1;
        let frame = |t_us: i64, name: &str, values: &[(&str, f64)]| {
            let (id, bytes) = trolley_pacmod_proto::encode_frame(p, name, values).expect(name);
            rx(t_us, id as u32, &bytes)
        };
        let mut c = Core::new(Some(p), VehicleConfig::default(), 5_000);
        let mut out = Vec::new();
        let mut cycle = |c: &mut Core, t_us: i64, gear: Option<f64>, speed: f64| {
            if let Some(g) = gear {
                c.on_frame(frame(t_us, "SHIFT_RPT", &[("OUTPUT_VALUE", g)]), &mut out);
            }
            let v = [("VEHICLE_SPEED", speed), ("VEHICLE_SPEED_VALID", 1.0)];
            c.on_frame(frame(t_us + 500, "VEHICLE_SPEED_RPT", &v), &mut out);
            c.on_idle(t_us + 10_000, &mut out);
            *out.last().unwrap()
        };
        let s = cycle(&mut c, 0, Some(1.0), 1.5);
        assert_eq!(s.speed_mps, -1.5, "reverse signs it");
        assert_ne!(s.flags & vehicle_flags::SPEED_SIGN_FROM_GEAR, 0);
        assert_eq!(s.gear, trolley_msgs::Gear::Reverse as u8);
        let s = cycle(&mut c, 33_000, Some(1.0), -1.5);
        assert_eq!(s.speed_mps, -1.5, "a signed report keeps its sign");
        assert_eq!(s.flags & vehicle_flags::SPEED_SIGN_FROM_GEAR, 0);
        let s = cycle(&mut c, 400_000, None, 1.5);
        assert_eq!(s.speed_mps, 1.5, "a stale shift report signs nothing");
        let s = cycle(&mut c, 433_000, Some(3.0), 1.5);
        assert_eq!(s.speed_mps, 1.5, "forward");
    }

    #[test]
    fn bad_frames_are_counted_never_decoded() {
        let mut c = Core::new(
            Some(Profile::Pacmod3V12_3_0),
            VehicleConfig::default(),
            5_000,
        );
        let mut out = Vec::new();
        c.on_frame(rx(0, 0x22C, &[1, 0, 0x10]), &mut out);
        c.on_frame(rx(1, 0x5A5, &[0; 8]), &mut out);
        c.on_frame(rx(2, 0x12C, &[0; 5]), &mut out);
        let mut e = CanFrame::new(0, &[0; 8]);
        e.error = true;
        e.id = CAN_ERR_BUSOFF;
        c.on_frame(
            Received {
                t_us: 3,
                mono_ns: 0,
                frame: e,
            },
            &mut out,
        );
        let k = c.counters();
        assert_eq!(
            (
                k.malformed,
                k.unknown,
                k.commands,
                k.bus_errors,
                k.bus_off,
                k.decoded
            ),
            (1, 1, 1, 1, 1, 0)
        );
        c.flush(&mut out);
        assert!(out.is_empty(), "nothing decoded, nothing published");
    }
}

#[cfg(test)]
mod index_tests {
    /// The PacMOD crate keeps its own signal indices (it depends on nothing of ours); they must
    /// equal the message contract's, because `VehicleState` carries them as bit positions.
    #[test]
    fn signal_indices_match_the_message_contract() {
        use trolley_msgs::vehicle_signal as m;
        use trolley_pacmod_proto::vehicle::signal as p;
        assert_eq!(
            [
                p::STEERING,
                p::SPEED,
                p::WHEEL_SPEED,
                p::BRAKE,
                p::ACCEL,
                p::SHIFT,
                p::GLOBAL,
                p::YAW_RATE,
                p::COUNT
            ],
            [
                m::STEERING,
                m::SPEED,
                m::WHEEL_SPEED,
                m::BRAKE,
                m::ACCEL,
                m::SHIFT,
                m::GLOBAL,
                m::YAW_RATE,
                m::COUNT
            ]
        );
    }
}
