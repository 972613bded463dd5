//! Every numeric flag of every command — taken from clap's definitions, so a new flag is swept
//! too — with `nan`, `inf`, `-1`, `0` and `1e300`: the command refuses it (exit 2 with one line
//! naming it) or runs sanely (a clean exit, or still running after a few seconds and ending
//! cleanly on SIGTERM); never a panic (101) or a death by signal.

use std::any::TypeId;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use trolley_bus::BusConfig;
use trolley_tests::workspace_bin;

const VALUES: [&str; 5] = ["nan", "inf", "-1", "0", "1e300"];

/// How long a command that accepted a value may run before it is asked to stop.
const RUN_FOR: Duration = Duration::from_secs(3);

fn numeric(arg: &clap::Arg) -> bool {
    let t = arg.get_value_parser().type_id();
    [
        TypeId::of::<f64>(),
        TypeId::of::<f32>(),
        TypeId::of::<u8>(),
        TypeId::of::<u16>(),
        TypeId::of::<u32>(),
        TypeId::of::<u64>(),
        TypeId::of::<usize>(),
        TypeId::of::<i64>(),
        TypeId::of::<i32>(),
    ]
    .iter()
    .any(|id| t == *id)
}

/// Every leaf command: (binary, subcommand path, its definition).
fn leaves() -> Vec<(&'static str, Vec<String>, clap::Command)> {
    fn walk(
        bin: &'static str,
        path: Vec<String>,
        c: &clap::Command,
        out: &mut Vec<(&'static str, Vec<String>, clap::Command)>,
    ) {
        let subs: Vec<&clap::Command> = c.get_subcommands().collect();
        if subs.is_empty() {
            out.push((bin, path, c.clone()));
            return;
        }
        for s in subs {
            if s.get_name() == "exec" || s.get_name() == "help" {
                continue; // `exec` hands over to a service, swept on its own
            }
            let mut p = path.clone();
            p.push(s.get_name().to_string());
            walk(bin, p, s, out);
        }
    }
    let mut out = Vec::new();
    walk("trolley", vec![], &trolley::cli::command(), &mut out);
    out.push(("trolley-vn300", vec![], trolley_vn300::cli::command()));
    out.push(("trolley-pacmod", vec![], trolley_pacmod::cli::command()));
    out.push((
        "trolley-estimator",
        vec![],
        trolley_estimator::cli::command(),
    ));
    out
}

/// A value for a required argument other than the swept one.
fn filler(path: &[String], arg: &clap::Arg, dir: &Path) -> Vec<String> {
    let data = |rel: &str| trolley_testdata::path(rel).display().to_string();
    let log = data("pacmod/logs/synthetic_gem_pacmod3_dbc12.3.0.log");
    let value = match (path.first().map(String::as_str), arg.get_id().as_str()) {
        (Some("vn300"), "file") => data("vn300/stream_mixed.bin"),
        (Some("pacmod"), "file") => log.clone(),
        (_, "topic") => "estimator/pose".into(),
        (_, "vn300") => data("vn300/instinct_vn310_gnss_ins_rebuilt.bin"),
        (_, "can") => log.clone(),
        (_, id) => dir.join(format!("{id}.out")).display().to_string(),
    };
    match arg.get_long() {
        Some(long) => vec![format!("--{long}"), value],
        None => vec![value],
    }
}

struct Case {
    bin: &'static str,
    args: Vec<String>,
}

fn cases(dir: &Path) -> Vec<Case> {
    let mut out = Vec::new();
    for (bin, path, cmd) in leaves() {
        for arg in cmd
            .get_arguments()
            .filter(|a| numeric(a) && a.get_long().is_some())
        {
            for v in VALUES {
                let mut args = path.clone();
                for other in cmd
                    .get_arguments()
                    .filter(|a| a.is_required_set() && a.get_id() != arg.get_id())
                {
                    args.extend(filler(&path, other, dir));
                }
                // replay needs an input to get as far as its flags.
                if path == ["replay"] {
                    args.extend(filler(
                        &path,
                        cmd.get_arguments().find(|a| a.get_id() == "can").unwrap(),
                        dir,
                    ));
                }
                // What clap requires through a group or a condition, which `is_required_set`
                // does not say: without it the command is refused before the swept flag.
                match path.first().map(String::as_str) {
                    Some("record") => {
                        args.extend(["--out".into(), dir.join("sweep.rec").display().to_string()])
                    }
                    Some("sim") => args.extend([
                        "--fast".into(),
                        "--out".into(),
                        dir.join("sim").display().to_string(),
                    ]),
                    _ => {}
                }
                // `--flag=value`: `-1` as its own word would be taken for a flag by clap.
                args.push(format!("--{}={v}", arg.get_long().unwrap()));
                out.push(Case { bin, args });
            }
        }
    }
    out
}

/// Runs one case; `Err` says what went wrong.
fn run(case: &Case, dir: &Path) -> Result<String, String> {
    let mut cmd = Command::new(workspace_bin(case.bin));
    cmd.args(&case.args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    BusConfig::isolated().apply_to(&mut cmd);
    let mut child = cmd.spawn().map_err(|e| e.to_string())?;
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().map_err(|e| e.to_string())? {
            break s;
        }
        if started.elapsed() > RUN_FOR {
            // Accepted and running: it must stop cleanly when asked.
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
            let end = Instant::now() + Duration::from_secs(3);
            loop {
                if child.try_wait().map_err(|e| e.to_string())?.is_some() {
                    break;
                }
                if Instant::now() > end {
                    let _ = child.kill();
                    return Err("still running 3 s after SIGTERM".into());
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let s = child.wait().map_err(|e| e.to_string())?;
            return match s.code() {
                Some(0) => Ok("ran; stopped cleanly on SIGTERM".into()),
                other => Err(format!("after SIGTERM: exit {other:?}")),
            };
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    use std::io::Read;
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut stderr);
    }
    let flag = case
        .args
        .last()
        .and_then(|a| a.split('=').next())
        .unwrap_or_default();
    // Refused before the swept flag was looked at: the case tested nothing.
    if stderr.contains("required arguments were not provided") {
        return Err(format!("the case misses a required argument: {stderr}"));
    }
    match status.code() {
        Some(2) if stderr.contains(flag) && stderr.trim().lines().count() == 1 => {
            Ok("refused".into())
        }
        Some(2) => Err(format!("exit 2 without one line naming {flag}: {stderr}")),
        Some(0 | 1 | 3) => Ok(format!("exit {}", status.code().unwrap())),
        Some(101) => Err(format!("panicked: {stderr}")),
        other => Err(format!("exit {other:?}: {stderr}")),
    }
}

#[test]
fn every_numeric_flag_refuses_hostile_values_or_runs_sanely() {
    let dir = std::env::temp_dir().join(format!("trolley-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cases = cases(&dir);
    let flags: std::collections::BTreeSet<String> = cases
        .iter()
        .map(|c| {
            let path: Vec<&str> = c
                .args
                .iter()
                .take_while(|a| !a.starts_with("--"))
                .map(String::as_str)
                .collect();
            let last = c.args.last().unwrap();
            format!(
                "{} {} {}",
                c.bin,
                path.join(" "),
                last.split('=').next().unwrap()
            )
        })
        .collect();
    assert!(
        cases.len() >= 5 * 15,
        "{} cases: the sweep found the flags",
        cases.len()
    );
    // A few at a time: most are refused at once, some run for RUN_FOR.
    let results: Vec<(String, Result<String, String>)> = std::thread::scope(|s| {
        let chunks: Vec<&[Case]> = cases.chunks(cases.len().div_ceil(4)).collect();
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|chunk| {
                let dir = &dir;
                s.spawn(move || {
                    chunk
                        .iter()
                        .map(|c| (format!("{} {}", c.bin, c.args.join(" ")), run(c, dir)))
                        .collect::<Vec<_>>()
                })
            })
            .flat_map(|h| h.join().unwrap())
            .collect();
        handles
    });
    let refused = results
        .iter()
        .filter(|r| matches!(&r.1, Ok(x) if x == "refused"))
        .count();
    eprintln!(
        "flag sweep: {} flags × {} values = {} runs, {refused} refused (exit 2), {} ran sanely",
        flags.len(),
        VALUES.len(),
        results.len(),
        results.iter().filter(|r| r.1.is_ok()).count() - refused
    );
    let bad: Vec<String> = results
        .iter()
        .filter_map(|(c, r)| r.as_ref().err().map(|e| format!("{c}: {e}")))
        .collect();
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    // README: 120 runs, 116 refused with one line naming the flag, 4 valid values that ran.
    assert!(
        refused as f64 >= 0.95 * results.len() as f64,
        "{refused} of {} refused",
        results.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn refusals_name_the_flag_on_one_line() {
    let dir = std::env::temp_dir().join(format!("trolley-sweep1-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for args in [
        vec!["echo", "estimator/pose", "--seconds=-1"],
        vec!["record", "--out", "x.rec", "--seconds", "nan"],
        vec!["sim", "--fast", "--seconds", "inf"],
        vec!["bench", "pipeline", "--max-seconds=-1"],
        vec!["bench", "pipeline", "--rate", "0"],
        vec![
            "calibrate",
            "steering",
            "--vn300",
            "a",
            "--can",
            "b",
            "--wheelbase",
            "0",
        ],
        vec!["demo", "--seconds", "1e300"],
    ] {
        let mut cmd = Command::new(workspace_bin("trolley"));
        cmd.args(&args).current_dir(&dir);
        BusConfig::isolated().apply_to(&mut cmd);
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        let flag = args
            .iter()
            .rev()
            .find(|a| a.starts_with("--"))
            .unwrap()
            .split('=')
            .next()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(flag) && err.trim().lines().count() == 1,
            "{args:?}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
