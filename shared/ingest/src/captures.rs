//! Captures → estimator inputs, the way `trolley replay`, `trolley calibrate`, the bench and
//! the tests read a drive: the same framer, conversion and PacMOD core as the live drivers.
//!
//! Capture timestamps (CLOCK_REALTIME µs of the recording host) serve as both host times of the
//! inputs; a raw binary VN-300 file has none, and its packets are timed by the sensor's own
//! TimeStartup.

use crate::pacmod::{Core, Received};
use crate::vn300::{HostTime, convert};
use trolley_capture::{LineError, candump, serial};
use trolley_msgs::Input;
use trolley_pacmod_proto::vehicle::VehicleConfig;
use trolley_vn300_proto::{Frame, Framer};

/// The PacMOD core's burst gap for captures, µs (the live driver's default).
pub const CAPTURE_BURST_GAP_US: i64 = 5_000;

/// The inputs of a VN-300 serial capture or raw binary file (`data` as read), in stream order.
pub fn vn300_inputs(data: &[u8]) -> Result<Vec<Input>, LineError> {
    let chunks = serial::read_all(data)?;
    let mut inputs = Vec::new();
    let mut framer = Framer::new();
    let mut push = |t: Option<i64>, f: Frame<'_>| {
        let Some(Ok(p)) = f.packet().map(|v| v.decode()) else {
            return;
        };
        let sensor = p
            .common
            .as_ref()
            .and_then(|c| c.time_startup)
            .or(p.time.as_ref().and_then(|t| t.time_startup))
            .unwrap_or(0);
        let ns = t.map_or(sensor, |us| (us.max(0) as u64) * 1000);
        let c = convert(
            &p,
            HostTime {
                mono_ns: ns,
                real_ns: ns,
            },
        );
        inputs.extend(c.imu.map(Input::Imu));
        inputs.extend(c.ins.map(Input::Ins));
        inputs.extend(c.gnss.into_iter().map(Input::Gnss));
    };
    for ch in &chunks {
        let t = ch.t.map(|m| m.0);
        framer.push(&ch.bytes, |f| push(t, f));
    }
    let last = chunks.last().and_then(|c| c.t).map(|m| m.0);
    framer.flush(|f| push(last, f));
    Ok(inputs)
}

/// The vehicle states of a `candump -L` log, decoded with `vehicle`'s steering map and wheel
/// geometry; each stamped (host and sensor time) with its burst's log time.
pub fn can_inputs(text: &str, vehicle: VehicleConfig) -> Result<Vec<Input>, LineError> {
    let records = candump::read_all(text)?;
    let mut core = Core::new(None, vehicle, CAPTURE_BURST_GAP_US);
    let mut out = Vec::new();
    for r in &records {
        core.on_frame(
            Received {
                t_us: r.t.0,
                mono_ns: 0,
                frame: r.frame,
            },
            &mut out,
        );
    }
    core.flush(&mut out);
    Ok(out
        .into_iter()
        .map(|mut s| {
            s.header.host_mono_ns = s.header.sensor_time_ns;
            Input::Vehicle(s)
        })
        .collect())
}

/// Orders inputs by (host time, source priority); equal keys keep their capture order.
pub fn order_by_time(inputs: &mut [Input]) {
    inputs.sort_by_key(|i| (i.header().host_mono_ns, i.priority()));
}
