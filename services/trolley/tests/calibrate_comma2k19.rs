//! Real data: the comma2k19 highway minute (steering never beyond a few degrees) must make the
//! steering calibration refuse rather than report a wrong ratio (estimator.md §2.2: a fit there
//! gives ≈ 27 against the car's 16.88).

use std::path::{Path, PathBuf};

fn npy(path: &Path) -> (Vec<usize>, Vec<f64>) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&b[..6], b"\x93NUMPY");
    let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = std::str::from_utf8(&b[10..10 + hlen]).unwrap();
    assert!(header.contains("'<f8'"), "{header}");
    let fortran = header.contains("'fortran_order': True");
    let shape_txt = &header[header.find("'shape': (").unwrap() + 10..];
    let shape: Vec<usize> = shape_txt[..shape_txt.find(')').unwrap()]
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let raw: Vec<f64> = b[10 + hlen..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    if fortran && shape.len() == 2 {
        let (n, m) = (shape[0], shape[1]);
        let mut rm = vec![0.0; n * m];
        for i in 0..n {
            for j in 0..m {
                rm[i * m + j] = raw[j * n + i];
            }
        }
        return (shape, rm);
    }
    (shape, raw)
}

#[test]
fn steering_calibration_refuses_the_highway_minute() {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/datasets/comma2k19_example1/processed_log");
    if !d.is_dir() {
        eprintln!("SKIP: {} not found", d.display());
        return;
    }
    let (_, gt) = npy(&d.join("IMU/gyro/t"));
    let (_, g) = npy(&d.join("IMU/gyro/value"));
    // [forward, right, down] → FLU z = −down.
    let gyro: Vec<(f64, f64)> = gt
        .iter()
        .enumerate()
        .map(|(i, t)| (*t, -g[3 * i + 2]))
        .collect();
    let (_, st) = npy(&d.join("CAN/speed/t"));
    let (_, sv) = npy(&d.join("CAN/speed/value"));
    let (_, sa) = npy(&d.join("CAN/steering_angle/value"));
    let vehicle: Vec<(f64, f64, f64)> = (0..st.len())
        .map(|i| (st[i], sv[i], sa[i].to_radians()))
        .collect();
    let refused = trolley::calibrate::fit(&gyro, &vehicle, 2.65).unwrap_err();
    eprintln!("refused: {refused}");
    assert!(refused.contains("few degrees"), "{refused}");
}
