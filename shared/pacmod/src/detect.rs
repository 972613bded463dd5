//! Telling PacMOD 2 from PacMOD 3, and the PacMOD 3 DBC generation, from the frames seen
//! (`docs/protocols.md#9-telling-pacmod-2-from-pacmod-3`).

use crate::defs::Profile;

/// PacMOD 2 is decided only after this long without PacMOD 3 evidence (3 report periods).
const PACMOD2_DWELL_US: i64 = 100_000;

/// What the detector concluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detection {
    /// Not enough evidence yet.
    Undecided,
    /// Decided.
    Decided(Profile),
}

/// Accumulates evidence frame by frame.
#[derive(Debug, Clone, Default)]
pub struct Detector {
    p3_evidence: bool,
    p2_global: bool,
    p2_steer_or_speed: bool,
    p2_first_us: Option<i64>,
    speed_dlc: Option<u8>,
    global2: bool,
}

impl Detector {
    /// A fresh detector.
    pub fn new() -> Self {
        Detector::default()
    }

    /// Feeds one frame (time in µs, any clock). Never uses 0x080/0x081 as evidence (they mean
    /// different things in the two generations).
    pub fn observe(&mut self, t_us: i64, id: u16, len: u8) -> Detection {
        match id {
            0x010 | 0x22C | 0x228 | 0x200 | 0x204 => self.p3_evidence = true,
            0x400 => {
                self.p3_evidence = true;
                self.speed_dlc = Some(len);
            }
            0x011 => {
                self.p3_evidence = true;
                self.global2 = true;
            }
            0x06A => self.p2_global = true,
            0x06E | 0x06F => self.p2_steer_or_speed = true,
            _ => {}
        }
        if self.p2_global && self.p2_steer_or_speed && self.p2_first_us.is_none() {
            self.p2_first_us = Some(t_us);
        }
        self.decision(t_us)
    }

    /// The decision as of `t_us`.
    pub fn decision(&self, t_us: i64) -> Detection {
        if self.p3_evidence {
            // The DBC generation needs VEHICLE_SPEED_RPT's length.
            return match self.speed_dlc {
                Some(2) => Detection::Decided(Profile::Pacmod3V14_1_0),
                Some(8) if !self.global2 => Detection::Decided(Profile::Pacmod3V3_4_1),
                Some(_) => Detection::Decided(Profile::Pacmod3V12_3_0),
                None => Detection::Undecided,
            };
        }
        match self.p2_first_us {
            Some(t0) if t_us - t0 >= PACMOD2_DWELL_US => Detection::Decided(Profile::Pacmod2V2_0_1),
            _ => Detection::Undecided,
        }
    }

    /// The best guess at the end of the evidence (a log that ends before the dwell time, or
    /// PacMOD 3 without a speed report): PacMOD 2 if its reports were seen, PacMOD 3 12.x if
    /// any PacMOD 3 report was seen.
    pub fn best_guess(&self) -> Option<Profile> {
        if self.p3_evidence {
            Some(match self.decision(i64::MAX) {
                Detection::Decided(p) => p,
                Detection::Undecided => Profile::Pacmod3V12_3_0,
            })
        } else if self.p2_global && self.p2_steer_or_speed {
            Some(Profile::Pacmod2V2_0_1)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pacmod3_generations_from_the_speed_report() {
        let mut d = Detector::new();
        assert_eq!(d.observe(0, 0x010, 8), Detection::Undecided);
        assert_eq!(
            d.observe(1, 0x400, 3),
            Detection::Decided(Profile::Pacmod3V12_3_0)
        );
        let mut d = Detector::new();
        assert_eq!(
            d.observe(0, 0x400, 2),
            Detection::Decided(Profile::Pacmod3V14_1_0)
        );
        let mut d = Detector::new();
        assert_eq!(
            d.observe(0, 0x400, 8),
            Detection::Decided(Profile::Pacmod3V3_4_1)
        );
    }

    #[test]
    fn pacmod2_after_dwell_and_not_from_ambiguous_ids() {
        let mut d = Detector::new();
        d.observe(0, 0x081, 8);
        d.observe(0, 0x080, 8);
        assert_eq!(d.observe(10, 0x06A, 8), Detection::Undecided);
        assert_eq!(d.observe(20, 0x06E, 8), Detection::Undecided);
        assert_eq!(
            d.observe(100_020, 0x064, 8),
            Detection::Decided(Profile::Pacmod2V2_0_1)
        );
        assert_eq!(Detector::new().best_guess(), None);
    }
}
