//! The VectorNav's frames (NED world, FRD body, 3-2-1 Euler angles in degrees on the wire) and
//! REP-103's (ENU world, FLU body, yaw 0 = east, counter-clockwise), converted here and only
//! here (the driver, `replay`, `calibrate` and the simulator all call these):
//!
//! * world vectors: (N, E, D) → (E, N, −D);
//! * body vectors: (x_fwd, y_right, z_down) → (x, −y, −z);
//! * attitude: R_ENU←FLU = T · R_NED←FRD · B with T = ((0 1 0), (1 0 0), (0 0 −1)),
//!   B = diag(1, −1, −1); yaw_ENU = π/2 − ψ, pitch = −θ, roll = φ;
//! * diagonal σ follow the same maps (swap N and E).
//!
//! Each map is its own inverse ([`enu_to_ned`] = [`ned_to_enu`], [`flu_to_frd`] = [`frd_to_flu`]).

use crate::wrap;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use std::f64::consts::FRAC_PI_2;

/// World vector NED → ENU.
pub fn ned_to_enu(v: [f64; 3]) -> [f64; 3] {
    [v[1], v[0], -v[2]]
}

/// World vector ENU → NED.
pub fn enu_to_ned(v: [f64; 3]) -> [f64; 3] {
    ned_to_enu(v)
}

/// Body vector FRD → FLU.
pub fn frd_to_flu(v: [f64; 3]) -> [f64; 3] {
    [v[0], -v[1], -v[2]]
}

/// Body vector FLU → FRD.
pub fn flu_to_frd(v: [f64; 3]) -> [f64; 3] {
    frd_to_flu(v)
}

/// Heading ψ (rad, NED: 0 = north, clockwise) → yaw (rad, ENU: 0 = east, counter-clockwise),
/// wrapped to (−π, π].
pub fn yaw_ned_to_enu(psi: f64) -> f64 {
    wrap(FRAC_PI_2 - psi)
}

/// Yaw (rad, ENU) → heading ψ (rad, NED), wrapped to (−π, π].
pub fn yaw_enu_to_ned(yaw: f64) -> f64 {
    wrap(FRAC_PI_2 - yaw)
}

/// R_NED←FRD from 3-2-1 Euler angles (yaw ψ, pitch θ, roll φ; rad).
pub fn r_ned_frd_from_ypr(yaw: f64, pitch: f64, roll: f64) -> Matrix3<f64> {
    *Rotation3::from_euler_angles(roll, pitch, yaw).matrix()
}

/// R_ENU←FLU from R_NED←FRD.
pub fn r_enu_flu(r_ned_frd: &Matrix3<f64>) -> Matrix3<f64> {
    let t = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let b = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    t * r_ned_frd * b
}

/// The attitude R_NED←FRD as REP-103 yaw/pitch/roll (rad, ZYX, FLU → ENU; yaw and roll wrapped
/// to (−π, π]) and the quaternion `[x, y, z, w]` of R_ENU←FLU.
pub fn attitude_enu(r_ned_frd: &Matrix3<f64>) -> ([f64; 3], [f64; 4]) {
    let rot = Rotation3::from_matrix_unchecked(r_enu_flu(r_ned_frd));
    let (roll, pitch, yaw) = rot.euler_angles();
    let q = UnitQuaternion::from_rotation_matrix(&rot);
    ([wrap(yaw), pitch, wrap(roll)], [q.i, q.j, q.k, q.w])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64) -> bool {
        wrap(a - b).abs() < 1e-9
    }

    #[test]
    fn level_unit_facing_north_points_along_enu_y() {
        // ψ = 0 (north) → yaw_ENU = +90°; a level unit at rest reads −g on FRD z → +g on FLU z.
        let (ypr, q) = attitude_enu(&r_ned_frd_from_ypr(0.0, 0.0, 0.0));
        assert!(close(ypr[0], FRAC_PI_2) && ypr[1].abs() < 1e-12 && ypr[2].abs() < 1e-12);
        let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
        let fwd = r * Vector3::x();
        assert!(
            (fwd - Vector3::y()).norm() < 1e-12,
            "forward points north: {fwd}"
        );
        assert_eq!(frd_to_flu([0.0, 0.0, -9.81]), [0.0, 0.0, 9.81]);
        assert_eq!(ned_to_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
    }

    #[test]
    fn the_maps_are_involutions() {
        let v = [0.3, -1.2, 7.5];
        assert_eq!(enu_to_ned(ned_to_enu(v)), v);
        assert_eq!(flu_to_frd(frd_to_flu(v)), v);
        for psi in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            assert!(close(yaw_enu_to_ned(yaw_ned_to_enu(psi)), psi));
        }
    }

    proptest! {
        #[test]
        fn euler_relations_match_the_matrix_form(yaw in -3.1f64..3.1, pitch in -1.5f64..1.5, roll in -3.1f64..3.1) {
            let (ypr, _) = attitude_enu(&r_ned_frd_from_ypr(yaw, pitch, roll));
            prop_assert!(close(ypr[0], yaw_ned_to_enu(yaw)), "yaw {} vs {}", ypr[0], FRAC_PI_2 - yaw);
            prop_assert!((ypr[1] + pitch).abs() < 1e-9, "pitch");
            prop_assert!(close(ypr[2], roll), "roll");
        }
    }
}
