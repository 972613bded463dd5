//! Scenarios as data: segments of target speed and steering-wheel angle.

use serde::Deserialize;

/// One segment of a drive.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Duration, s.
    pub seconds: f64,
    /// Target speed, m/s (negative = reverse).
    pub speed: f64,
    /// Target steering-wheel angle, rad (CCW positive).
    pub steering: f64,
    /// An overpass: GNSS outage during this segment.
    #[serde(default)]
    pub gnss_outage: bool,
}

/// A drive: segments in order, repeated when `looped`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Segments.
    pub segments: Vec<Segment>,
}

const fn seg(seconds: f64, speed: f64, steering: f64) -> Segment {
    Segment {
        seconds,
        speed,
        steering,
        gnss_outage: false,
    }
}

impl Scenario {
    /// The campus loop: straights, tight turns, stops, a reverse, a long stop, an overpass.
    pub fn campus_loop() -> Self {
        let mut segments = vec![
            seg(4.0, 0.0, 0.0),
            seg(8.0, 4.0, 0.0),
            seg(5.0, 3.0, 4.0),
            seg(6.0, 5.0, 0.0),
            seg(8.0, 0.0, 0.0),
            seg(5.0, 3.0, -6.0),
            Segment {
                seconds: 6.0,
                speed: 5.5,
                steering: 0.0,
                gnss_outage: true,
            },
            seg(6.0, 3.5, 2.5),
            seg(8.0, 0.0, 0.0),
            seg(4.0, -1.2, -2.0),
            seg(3.0, 0.0, 0.0),
            seg(6.0, 4.0, 3.0),
            seg(5.0, 5.0, 0.0),
            seg(20.0, 0.0, 0.0),
        ];
        segments.push(seg(6.0, 3.0, -3.0));
        Scenario {
            name: "campus_loop".into(),
            segments,
        }
    }

    /// Total duration of one pass, s.
    pub fn duration(&self) -> f64 {
        self.segments.iter().map(|s| s.seconds).sum()
    }

    /// The segment active at `t` (looping).
    pub fn at(&self, t: f64) -> &Segment {
        let mut x = t.rem_euclid(self.duration().max(1e-9));
        for s in &self.segments {
            if x < s.seconds {
                return s;
            }
            x -= s.seconds;
        }
        self.segments.last().expect("non-empty scenario")
    }
}
