//! Leaf geometry shared by every layer of trolley (ingest, estimation, simulation, the CLI):
//! nothing here knows a sensor, a filter or a process.
//!
//! * [`wgs84`]: latitude/longitude/altitude ↔ ECEF ↔ a local ENU frame at a [`Datum`];
//! * [`frames`]: the VectorNav's NED world / FRD body frames ↔ REP-103 ENU / FLU, written once;
//! * [`wrap`]: angles to (−π, π];
//! * [`GRAVITY`], [`EARTH_RATE`]: the constants the filters and the calibration use.
//!
//! ```
//! use trolley_geo::{Datum, frames, wrap};
//! let datum = Datum::new(30.6187, -96.3365, 100.0);
//! let enu = datum.to_enu(30.6188, -96.3365, 100.0);
//! assert!((enu[1] - 11.09).abs() < 0.01); // 0.0001° north ≈ 11 m
//! assert_eq!(frames::ned_to_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
//! assert!((wrap(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
//! ```

pub mod frames;
pub mod wgs84;

pub use wgs84::{Datum, ecef_to_lla, lla_to_ecef};

/// Standard gravity, m/s² (the magnitude the strapdown model and the calibration assume).
pub const GRAVITY: f64 = 9.80665;

/// Earth's rotation rate, rad/s (WGS-84).
pub const EARTH_RATE: f64 = 7.292_115e-5;

/// Wraps an angle to (−π, π], rad.
pub fn wrap(a: f64) -> f64 {
    use std::f64::consts::PI;
    let mut x = (a + PI).rem_euclid(2.0 * PI) - PI;
    if x <= -PI {
        x += 2.0 * PI;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::wrap;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_keeps_pi_and_maps_minus_pi_to_pi() {
        assert_eq!(wrap(PI), PI);
        assert_eq!(wrap(-PI), PI);
        assert_eq!(wrap(0.0), 0.0);
        assert!((wrap(2.0 * PI + 0.25) - 0.25).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn wrap_lands_in_the_half_open_interval_and_keeps_the_direction(a in -1e4f64..1e4) {
            let w = wrap(a);
            prop_assert!(w > -PI && w <= PI, "{w}");
            prop_assert!((w.sin() - a.sin()).abs() < 1e-9 && (w.cos() - a.cos()).abs() < 1e-9);
        }
    }
}
