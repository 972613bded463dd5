//! WGS-84 geodesy: latitude/longitude/altitude ↔ ECEF ↔ a local ENU tangent plane at a datum.
//! Exact rotation at the datum (no flat-earth shortcut, no UTM).

use nalgebra::{Matrix3, Vector3};

/// WGS-84 semi-major axis, m.
pub const A: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const F: f64 = 1.0 / 298.257_223_563;
const E2: f64 = F * (2.0 - F);

/// Geodetic (lat °, lon °, h m above the ellipsoid) → ECEF (m).
pub fn lla_to_ecef(lat_deg: f64, lon_deg: f64, h: f64) -> Vector3<f64> {
    let (lat, lon) = (lat_deg.to_radians(), lon_deg.to_radians());
    let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
    Vector3::new(
        (n + h) * lat.cos() * lon.cos(),
        (n + h) * lat.cos() * lon.sin(),
        (n * (1.0 - E2) + h) * lat.sin(),
    )
}

/// ECEF (m) → geodetic (lat °, lon °, h m). Bowring's start, then Newton iterations to < 1e-12.
pub fn ecef_to_lla(p: &Vector3<f64>) -> (f64, f64, f64) {
    let lon = p.y.atan2(p.x);
    let r = (p.x * p.x + p.y * p.y).sqrt();
    let mut lat = p.z.atan2(r * (1.0 - E2));
    let mut h = 0.0;
    for _ in 0..10 {
        let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
        h = if lat.cos().abs() > 1e-12 {
            r / lat.cos() - n
        } else {
            p.z.abs() - n * (1.0 - E2)
        };
        let next = p.z.atan2(r * (1.0 - E2 * n / (n + h)));
        if (next - lat).abs() < 1e-13 {
            lat = next;
            break;
        }
        lat = next;
    }
    (lat.to_degrees(), lon.to_degrees(), h)
}

/// The origin of the local ENU frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Datum {
    /// Latitude, °.
    pub lat_deg: f64,
    /// Longitude, °.
    pub lon_deg: f64,
    /// Altitude, m (ellipsoid).
    pub alt_m: f64,
    ecef: Vector3<f64>,
    /// ECEF → ENU rotation.
    r: Matrix3<f64>,
}

impl Datum {
    /// A datum at (lat °, lon °, alt m).
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        let (la, lo) = (lat_deg.to_radians(), lon_deg.to_radians());
        let r = Matrix3::new(
            -lo.sin(),
            lo.cos(),
            0.0,
            -la.sin() * lo.cos(),
            -la.sin() * lo.sin(),
            la.cos(),
            la.cos() * lo.cos(),
            la.cos() * lo.sin(),
            la.sin(),
        );
        Datum {
            lat_deg,
            lon_deg,
            alt_m,
            ecef: lla_to_ecef(lat_deg, lon_deg, alt_m),
            r,
        }
    }

    /// LLA → ENU (m) in this datum's frame.
    pub fn to_enu(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> [f64; 3] {
        let d = lla_to_ecef(lat_deg, lon_deg, alt_m) - self.ecef;
        let e = self.r * d;
        [e.x, e.y, e.z]
    }

    /// ENU (m) → LLA.
    pub fn to_lla(&self, enu: [f64; 3]) -> (f64, f64, f64) {
        let d = self.r.transpose() * Vector3::new(enu[0], enu[1], enu[2]);
        ecef_to_lla(&(self.ecef + d))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn known_ecef_points() {
        let p = lla_to_ecef(0.0, 0.0, 0.0);
        assert!((p - Vector3::new(A, 0.0, 0.0)).norm() < 1e-6);
        let pole = lla_to_ecef(90.0, 0.0, 0.0);
        assert!(
            (pole.z - 6_356_752.314_245).abs() < 1e-3,
            "polar radius {}",
            pole.z
        );
        let (lat, lon, h) = ecef_to_lla(&lla_to_ecef(51.423964, 5.494271, 100.0));
        assert!(
            (lat - 51.423964).abs() < 1e-10
                && (lon - 5.494271).abs() < 1e-10
                && (h - 100.0).abs() < 1e-6
        );
    }

    #[test]
    fn enu_axes_point_east_north_up() {
        let d = Datum::new(40.0, -88.0, 200.0);
        let north = d.to_enu(40.0 + 1e-5, -88.0, 200.0);
        assert!(north[1] > 1.1 && north[0].abs() < 1e-6, "{north:?}");
        let east = d.to_enu(40.0, -88.0 + 1e-5, 200.0);
        assert!(east[0] > 0.8 && east[1].abs() < 1e-6, "{east:?}");
        let up = d.to_enu(40.0, -88.0, 210.0);
        assert!((up[2] - 10.0).abs() < 1e-6);
    }

    proptest! {
        #[test]
        fn lla_enu_round_trip_below_a_millimetre(lat in -80.0f64..80.0, lon in -179.0f64..179.0, e in -5000.0f64..5000.0, n in -5000.0f64..5000.0, u in -100.0f64..100.0) {
            let d = Datum::new(lat, lon, 50.0);
            let (la, lo, h) = d.to_lla([e, n, u]);
            let back = d.to_enu(la, lo, h);
            prop_assert!(((back[0] - e).powi(2) + (back[1] - n).powi(2) + (back[2] - u).powi(2)).sqrt() < 1e-3);
        }
    }
}
