//! What every filter model must do, written once and run over both filters (after iceoryx2's
//! conformance suites): a start puts the fixed point on its fix, a position update pulls the
//! pose toward the fix and a far one is gated out, a frozen position holds, a re-anchor lands
//! the point on the fix, the INS error restarts at zero with its σ, ZUPT stops the cart, the
//! wheel speed sets the speed, and a pose ahead predicts on a copy.

use super::filter::{FilterModel, Fix, Fusion, Start};
use super::params::{Ctx, Params};
use crate::config::FusionConfig;
use crate::kalman::UpdateOutcome;
use crate::planar::Ekf;
use crate::strapdown::Strapdown;
use trolley_geo::{Datum, GRAVITY};

/// The fixed point of the starts: 1.2 m ahead and 0.3 m left of the rear axle, 1.5 m up.
const ARM: [f64; 3] = [1.2, 0.3, 1.5];
const FIX: [f64; 3] = [10.0, -4.0, 2.0];
const HEADING: f64 = 0.7;

fn params() -> Params {
    Params::new(FusionConfig::default())
}

/// The context of a cart at rest, level, with a fresh IMU sample.
fn ctx(p: &Params) -> Ctx<'_> {
    Ctx::new(p, Some(([0.0, 0.0, GRAVITY], [0.0; 3])), false, 0.25)
}

fn started<F: FilterModel>(speed: f64) -> F {
    F::start(&Start {
        speed,
        ins_error_sigma: 0.25,
        tilt: Some((0.0, 0.0)),
        ..Start::new(FIX, [0.5; 3], ARM, (HEADING, 0.05))
    })
}

/// The innovation of a GNSS fix at `z` of the point at `ARM` (rows east, north).
fn innovation<F: FilterModel>(
    f: &mut F,
    p: &Params,
    z: [f64; 3],
    sigma: f64,
) -> (Fusion, [f64; 2]) {
    let out = f.position(&ctx(p), Fix::Gnss, z, [sigma; 3], ARM);
    match out {
        Fusion::Done(u) => (out, [u.innovation[0], u.innovation[1]]),
        _ => panic!("a position update must be taken: {out:?}"),
    }
}

fn position_of<F: FilterModel>(f: &F, p: &Params) -> [f64; 2] {
    let pose = f.pose(&ctx(p), 0.0, &Datum::new(30.0, -96.0, 0.0));
    [pose.position_enu[0], pose.position_enu[1]]
}

fn a_start_puts_the_fixed_point_on_its_fix<F: FilterModel + Clone>() {
    let p = params();
    let mut f: F = started(0.0);
    let (_, y) = innovation(&mut f, &p, FIX, 0.5);
    assert!(y[0].abs() < 1e-9 && y[1].abs() < 1e-9, "innovation {y:?}");
    assert!(f.kalman().is_finite());
    assert_eq!(
        f.layout().n(),
        f.layout().blocks.last().unwrap().block.end()
    );
}

fn a_position_update_pulls_toward_the_fix_and_a_far_one_is_gated_out<F: FilterModel + Clone>() {
    let p = params();
    let mut f: F = started(0.0);
    let before = position_of(&f, &p);
    let z = [FIX[0] + 0.6, FIX[1], FIX[2]];
    let (out, _) = innovation(&mut f, &p, z, 0.5);
    assert!(matches!(out, Fusion::Done(u) if matches!(u.outcome, UpdateOutcome::Applied(_))));
    let after = position_of(&f, &p);
    assert!(
        after[0] > before[0] + 0.1 && after[0] < before[0] + 0.6,
        "{before:?} → {after:?}"
    );
    let n = f.kalman().likelihood().count;
    let (out, _) = innovation(&mut f, &p, [FIX[0] + 500.0, FIX[1], FIX[2]], 0.5);
    let Fusion::Done(u) = out else { unreachable!() };
    assert!(matches!(u.outcome, UpdateOutcome::Rejected(_)), "{u:?}");
    assert!(u.test_ratio() > 1.0);
    assert_eq!(
        position_of(&f, &p),
        after,
        "a rejected update changes nothing"
    );
    assert_eq!(f.kalman().likelihood().count, n + 1, "counted at the gate");
}

fn a_frozen_position_holds<F: FilterModel + Clone>() {
    let p = params();
    let mut f: F = started(0.0);
    f.freeze_position(true);
    let before = position_of(&f, &p);
    innovation(&mut f, &p, [FIX[0] + 0.6, FIX[1] - 0.4, FIX[2]], 0.5);
    assert_eq!(position_of(&f, &p), before);
    f.freeze_position(false);
    innovation(&mut f, &p, [FIX[0] + 0.6, FIX[1] - 0.4, FIX[2]], 0.5);
    assert_ne!(position_of(&f, &p), before);
}

fn a_reanchor_lands_the_point_on_the_fix<F: FilterModel + Clone>() {
    let p = params();
    let mut f: F = started(0.0);
    let z = [FIX[0] + 30.0, FIX[1] - 20.0, FIX[2]];
    f.reanchor(z, [0.5; 3], ARM);
    let (_, y) = innovation(&mut f, &p, z, 0.5);
    assert!(y[0].abs() < 1e-9 && y[1].abs() < 1e-9, "{y:?}");
}

fn the_ins_error_restarts_at_zero_with_its_sigma<F: FilterModel + Clone>() {
    let p = params();
    let mut f: F = started(0.0);
    // Teach the filter an INS error: the INS reports the point 0.4 m east of the GNSS.
    for _ in 0..50 {
        f.position(&ctx(&p), Fix::Gnss, FIX, [0.05; 3], ARM);
        f.position(
            &ctx(&p),
            Fix::Ins,
            [FIX[0] + 0.4, FIX[1], FIX[2]],
            [0.05; 3],
            ARM,
        );
    }
    let e = f.layout().ins_error;
    let (learned, _) = f.kalman().estimate(e.idx);
    assert!(learned > 0.2, "learned an INS error of {learned} m");
    f.restart_ins_error(0.7);
    for i in e.range() {
        let (v, s) = f.kalman().estimate(i);
        assert_eq!((v, s), (0.0, 0.7));
    }
}

fn zupt_stops_the_cart_and_the_wheel_speed_sets_the_speed<F: FilterModel + Clone>() {
    let p = params();
    let mut f: F = started(0.0);
    for _ in 0..30 {
        f.wheel_speed(&ctx(&p), 2.0);
    }
    assert!(
        (f.forward_speed() - 2.0).abs() < 0.1,
        "{}",
        f.forward_speed()
    );
    // Rolling at 2 m/s, a zero velocity is gated out.
    let Fusion::Done(u) = f.zupt(&ctx(&p)) else {
        panic!("ZUPT is taken")
    };
    assert!(matches!(u.outcome, UpdateOutcome::Rejected(_)), "{u:?}");
    // Braking to a stop, 0.1 s apart.
    for k in (0..20).rev() {
        f.predict(0.1, &ctx(&p));
        f.wheel_speed(&ctx(&p), 0.1 * k as f64);
    }
    for _ in 0..30 {
        let Fusion::Done(u) = f.zupt(&ctx(&p)) else {
            panic!("ZUPT is taken")
        };
        assert!(matches!(u.outcome, UpdateOutcome::Applied(_)), "{u:?}");
    }
    assert!(f.forward_speed().abs() < 0.01, "{}", f.forward_speed());
}

fn a_pose_ahead_predicts_on_a_copy<F: FilterModel + Clone + PartialEq + std::fmt::Debug>() {
    let p = params();
    let f: F = started(3.0);
    let copy = f.clone();
    let now = position_of(&f, &p);
    let ahead = f.pose(&ctx(&p), 0.5, &Datum::new(30.0, -96.0, 0.0));
    assert_eq!(f, copy, "the filter is unchanged");
    let moved = (ahead.position_enu[0] - now[0]).hypot(ahead.position_enu[1] - now[1]);
    assert!((moved - 1.5).abs() < 0.05, "3 m/s for 0.5 s: {moved} m");
    let dir = (ahead.position_enu[1] - now[1]).atan2(ahead.position_enu[0] - now[0]);
    assert!((dir - HEADING).abs() < 0.01, "along the heading: {dir}");
}

macro_rules! conformance {
    ($($test:ident),* $(,)?) => {
        mod planar {
            $( #[test] fn $test() { super::$test::<super::Ekf>(); } )*
        }
        mod spatial {
            $( #[test] fn $test() { super::$test::<super::Strapdown>(); } )*
        }
    };
}

conformance!(
    a_start_puts_the_fixed_point_on_its_fix,
    a_position_update_pulls_toward_the_fix_and_a_far_one_is_gated_out,
    a_frozen_position_holds,
    a_reanchor_lands_the_point_on_the_fix,
    the_ins_error_restarts_at_zero_with_its_sigma,
    zupt_stops_the_cart_and_the_wheel_speed_sets_the_speed,
    a_pose_ahead_predicts_on_a_copy,
);

#[test]
fn the_filters_say_what_they_cannot_take() {
    let p = params();
    let mut planar: Ekf = started(2.0);
    assert_eq!(planar.nhc(&ctx(&p)), Fusion::Unsupported);
    let mut spatial: Strapdown = started(2.0);
    assert_eq!(spatial.gyro(&ctx(&p), 0.1), Fusion::Unsupported);
    let no_imu = Ctx::new(&p, None, false, 0.25);
    assert_eq!(spatial.bicycle(&no_imu, 0.1), Fusion::NeedsImu);
    assert_eq!(spatial.zaru(&no_imu), Fusion::NeedsImu);
}
