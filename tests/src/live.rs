//! A live pipeline for consumer tests: a simulated drive's captures published by
//! `trolley replay --realtime` at their recorded pace into a live `trolley-estimator`, in a domain
//! of its own, with a reference subscriber that records every pose.

use crate::{Proc, workspace_bin};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_msgs::{Pose, PoseMode};

/// The running pipeline; everything stops when it is dropped.
pub struct LiveDrive {
    /// The bus domain.
    pub domain: BusConfig,
    /// The drive's files (captures, truth.csv, estimator.toml).
    pub dir: PathBuf,
    /// Every pose the reference subscriber received, in order.
    pub record: Arc<Mutex<Vec<Pose>>>,
    estimator: Option<Proc>,
    replay: Child,
    stop: Arc<AtomicBool>,
    recorder: Option<std::thread::JoinHandle<()>>,
}

impl LiveDrive {
    /// Simulates `seconds` of driving into a fresh directory named after `name`, then starts
    /// the estimator (its `[estimator]` for the simulator plus `extra_toml`) and the realtime
    /// replay, and waits for the first fused pose.
    pub fn start(name: &str, seconds: f64, extra_toml: &str) -> LiveDrive {
        LiveDrive::start_in(name, seconds, extra_toml, BusConfig::isolated(), 1)
    }

    /// [`LiveDrive::start`] in a given domain (e.g. with a vehicle namespace), the drive
    /// simulated with `seed`.
    pub fn start_in(
        name: &str,
        seconds: f64,
        extra_toml: &str,
        domain: BusConfig,
        seed: u64,
    ) -> LiveDrive {
        let dir = std::env::temp_dir().join(format!("trolley-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let st = Command::new(workspace_bin("trolley"))
            .args(["sim", "--fast", "--seconds", &seconds.to_string()])
            .args(["--seed", &seed.to_string(), "--out"])
            .arg(&dir)
            .status()
            .unwrap();
        assert!(st.success(), "trolley sim");
        let cfg = dir.join("estimator.toml");
        let toml = format!(
            "{}\n{extra_toml}\n",
            trolley::cmd::demo::estimator_toml_for_sim("auto")
        );
        std::fs::write(&cfg, toml).unwrap();
        let record = Arc::new(Mutex::new(Vec::<Pose>::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let recorder = {
            let (record, stop, domain) = (record.clone(), stop.clone(), domain.clone());
            std::thread::spawn(move || {
                let bus = Bus::open("reference", &domain).unwrap();
                let poses = bus.subscriber::<Pose>(Topic::Pose).unwrap();
                while !stop.load(Ordering::Relaxed) {
                    poses.drain(|p| record.lock().unwrap().push(*p)).unwrap();
                    std::thread::sleep(Duration::from_millis(1));
                }
                poses.drain(|p| record.lock().unwrap().push(*p)).unwrap();
            })
        };
        let mut live = LiveDrive {
            estimator: None,
            replay: {
                let mut replay = Command::new(workspace_bin("trolley"));
                replay.arg("--config").arg(&cfg);
                replay.args(["replay", "--realtime"]);
                replay.arg("--vn300").arg(dir.join("vn300.cap"));
                replay.arg("--can").arg(dir.join("pacmod.log"));
                replay.arg("--out").arg(dir.join("poses.csv"));
                replay.stdout(Stdio::null());
                domain.apply_to(&mut replay);
                replay.spawn().unwrap()
            },
            domain,
            dir,
            record,
            stop,
            recorder: Some(recorder),
        };
        live.start_estimator();
        let t0 = Instant::now();
        while !live
            .record
            .lock()
            .unwrap()
            .iter()
            .any(|p| p.mode == PoseMode::Ins as u8)
        {
            assert!(t0.elapsed() < Duration::from_secs(20), "no fused pose");
            std::thread::sleep(Duration::from_millis(50));
        }
        live
    }

    /// (Re)starts the estimator.
    pub fn start_estimator(&mut self) {
        let cfg = self.dir.join("estimator.toml");
        self.estimator = Some(Proc::spawn(
            &workspace_bin("trolley-estimator"),
            &["--config", cfg.to_str().unwrap()],
            &self.domain,
        ));
    }

    /// SIGKILLs the estimator and waits until it is gone.
    pub fn kill_estimator(&mut self) {
        if let Some(mut e) = self.estimator.take() {
            e.signal(libc::SIGKILL);
            let _ = e.wait_exit(Duration::from_secs(5));
        }
    }

    /// Stops the reference subscriber and returns every pose it received.
    pub fn finish_record(&mut self) -> Vec<Pose> {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(r) = self.recorder.take() {
            r.join().unwrap();
        }
        self.record.lock().unwrap().clone()
    }
}

impl Drop for LiveDrive {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.replay.kill();
        let _ = self.replay.wait();
        self.estimator = None;
        if let Some(r) = self.recorder.take() {
            let _ = r.join();
        }
        self.domain.remove_files();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}
