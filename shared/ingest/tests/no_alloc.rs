//! No allocation in the drivers' steady state: after a warm-up, framing, decoding and
//! converting the VN-300's byte stream (as `trolley-vn300` does for every read), and decoding
//! and folding PacMOD frames into vehicle states (as `trolley-pacmod` does for every frame),
//! allocate nothing (a counting global allocator). The bus's own share — iceoryx2's publish —
//! is counted in trolley-bus's `no_alloc` test.

use trolley_alloc_count::allocations;
use trolley_capture::candump;
use trolley_ingest::pacmod::{Core, Received};
use trolley_ingest::vn300::{HostTime, convert};
use trolley_pacmod_proto::vehicle::VehicleConfig;
use trolley_vn300_proto::{FrameKind, Framer};

#[global_allocator]
static GLOBAL: trolley_alloc_count::Counting = trolley_alloc_count::Counting;

/// One pass over `stream` in `chunk`-byte reads: frames, decodes and converts every packet;
/// returns the messages made.
fn vn300_pass(framer: &mut Framer, stream: &[u8], chunk: usize) -> u64 {
    let mut made = 0u64;
    for c in stream.chunks(chunk) {
        framer.push(c, |f| {
            if f.kind != FrameKind::Binary {
                return;
            }
            if let Some(Ok(p)) = f.packet().map(|v| v.decode()) {
                let m = convert(&p, HostTime::default());
                made += m.imu.is_some() as u64
                    + m.ins.is_some() as u64
                    + m.gnss.iter().flatten().count() as u64;
            }
        });
    }
    made
}

#[test]
fn the_vn300_path_allocates_nothing() {
    let mut stream = Vec::new();
    for f in [
        "vn300/stream_mixed.bin",
        "vn300/instinct_vn310_imu_rebuilt.bin",
        "vn300/instinct_vn310_gnss_ins_rebuilt.bin",
    ] {
        stream.extend(trolley_testdata::read(f));
    }
    let mut framer = Framer::new();
    vn300_pass(&mut framer, &stream, 4096); // warm-up
    for chunk in [1, 7, 64, 4096] {
        let mut made = 0;
        let n = allocations(|| made = vn300_pass(&mut framer, &stream, chunk));
        assert!(made > 20, "{made} messages");
        assert_eq!(
            n, 0,
            "{n} allocations for {made} messages in {chunk}-byte reads"
        );
    }
}

#[test]
fn the_pacmod_path_allocates_nothing() {
    for log in [
        "pacmod/logs/synthetic_gem_pacmod3_dbc12.3.0.log",
        "pacmod/logs/synthetic_gem_pacmod2_dbc2.0.1.log",
    ] {
        let records = candump::read_all(&trolley_testdata::read_to_string(log)).unwrap();
        let frames: Vec<Received> = records
            .iter()
            .map(|r| Received {
                t_us: r.t.0,
                mono_ns: 0,
                frame: r.frame,
            })
            .collect();
        let (warm, steady) = frames.split_at(frames.len() / 2);
        let mut core = Core::new(None, VehicleConfig::default(), 2_000);
        let mut out = Vec::with_capacity(16);
        for &rx in warm {
            core.on_frame(rx, &mut out);
            out.clear();
        }
        let mut states = 0;
        let n = allocations(|| {
            for &rx in steady {
                core.on_frame(rx, &mut out);
                states += out.len();
                out.clear();
            }
        });
        assert!(states > 10, "{log}: {states} states");
        assert_eq!(n, 0, "{log}: {n} allocations for {} frames", steady.len());
    }
}
