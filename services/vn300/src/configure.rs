//! The configuration dialogue with the sensor (`docs/protocols.md#54-the-golf-cart-configuration`): pause asynchronous output, turn
//! the ASCII outputs off on both ports, write the three binary outputs, check every reply,
//! retry, report `$VNERR` with its meaning, resume.

use crate::link::Link;
use std::io;
use std::time::{Duration, Instant};
use trolley_config::SensorSection;
use trolley_vn300_proto::ascii::{
    BinaryOutput, Checksum, Command, Reply, VnError, golf_cart_outputs, parse_reply,
};
use trolley_vn300_proto::{FrameKind, Framer};

/// Why the dialogue failed.
#[derive(Debug)]
pub enum DialogueError {
    /// The link failed.
    Io(io::Error),
    /// No matching reply after every retry.
    NoReply(String),
    /// The sensor answered `$VNERR`.
    Sensor {
        /// The command line sent.
        command: String,
        /// The error.
        error: VnError,
    },
    /// A reply that does not echo what was written.
    Mismatch {
        /// The command sent.
        command: String,
        /// What came back.
        reply: String,
    },
}

impl std::fmt::Display for DialogueError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DialogueError::Io(e) => write!(f, "serial link: {e}"),
            DialogueError::NoReply(c) => write!(f, "no reply to {c}"),
            DialogueError::Sensor { command, error } => write!(f, "{command} → {error}"),
            DialogueError::Mismatch { command, reply } => {
                write!(f, "{command} → unexpected reply {reply}")
            }
        }
    }
}

impl std::error::Error for DialogueError {}

/// Sends commands and waits for their replies, amid whatever the sensor streams.
pub struct Dialogue<'a> {
    link: &'a mut dyn Link,
    framer: &'a mut Framer,
    timeout: Duration,
    retries: u32,
    /// Binary packets that arrived during the dialogue (dropped, counted).
    pub packets_ignored: u64,
}

impl<'a> Dialogue<'a> {
    /// A dialogue over `link`, framing with the driver's `framer` (its counters go on).
    pub fn new(
        link: &'a mut dyn Link,
        framer: &'a mut Framer,
        timeout: Duration,
        retries: u32,
    ) -> Self {
        Dialogue {
            link,
            framer,
            timeout,
            retries: retries.max(1),
            packets_ignored: 0,
        }
    }

    /// Sends `cmd` and returns its reply; retries on silence and on `$VNERR` 2/3 (buffer
    /// overflow, bad checksum: transmission problems); other errors are returned at once.
    pub fn request(&mut self, cmd: &Command) -> Result<Reply, DialogueError> {
        let line = cmd.to_line(Checksum::Xor8);
        let shown = line.trim_end().to_string();
        for attempt in 0..self.retries {
            self.link
                .write_all(line.as_bytes())
                .map_err(DialogueError::Io)?;
            match self.await_reply(cmd)? {
                Some(Reply::Error(e)) if matches!(e.0, 2 | 3) && attempt + 1 < self.retries => {
                    tracing::warn!(command = %shown, error = %e, "retrying");
                }
                Some(Reply::Error(error)) => {
                    return Err(DialogueError::Sensor {
                        command: shown,
                        error,
                    });
                }
                Some(reply) => return Ok(reply),
                None => tracing::debug!(command = %shown, attempt, "no reply yet"),
            }
        }
        Err(DialogueError::NoReply(shown))
    }

    fn await_reply(&mut self, cmd: &Command) -> Result<Option<Reply>, DialogueError> {
        let deadline = Instant::now() + self.timeout;
        let mut buf = [0u8; 4096];
        let mut found = None;
        while found.is_none() && Instant::now() < deadline {
            let n = self.link.read(&mut buf).map_err(DialogueError::Io)?;
            let ignored = &mut self.packets_ignored;
            let on_frame = |f: trolley_vn300_proto::Frame<'_>| match f.kind {
                FrameKind::Ascii => {
                    if let Ok(r) = parse_reply(f.bytes)
                        && found.is_none()
                        && cmd.is_answered_by(&r)
                    {
                        found = Some(r);
                    }
                }
                FrameKind::Binary => *ignored += 1,
            };
            if n == 0 {
                // The line is idle: an incomplete candidate is no packet.
                self.framer.flush(on_frame);
            } else {
                self.framer.push(&buf[..n], on_frame);
            }
        }
        Ok(found)
    }

    /// Writes a register and checks that the echo repeats the value.
    pub fn write_register(&mut self, id: u8, value: &str) -> Result<(), DialogueError> {
        let cmd = Command::WriteRegister(id, value.to_string());
        match self.request(&cmd)? {
            Reply::WriteRegister { values, .. } if same_values(&values.join(","), value) => Ok(()),
            other => Err(DialogueError::Mismatch {
                command: cmd.body(),
                reply: format!("{other:?}"),
            }),
        }
    }
}

/// Compares register values as the sensor formats them (case, leading zeros of numbers).
fn same_values(a: &str, b: &str) -> bool {
    let norm = |s: &str| -> Vec<String> {
        s.split(',')
            .map(|p| {
                let p = p.trim();
                match u64::from_str_radix(p, 16) {
                    Ok(v) => format!("{v:X}"),
                    Err(_) => p.to_ascii_uppercase(),
                }
            })
            .collect()
    };
    norm(a) == norm(b)
}

/// What the configuration did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigureReport {
    /// Register 1 (model), when it answered.
    pub model: Option<String>,
    /// The ImuRate used for the divisors, Hz.
    pub imu_rate_hz: u32,
    /// The binary outputs written.
    pub outputs: Vec<BinaryOutput>,
    /// True when ASCII output was turned off on both ports (false: the current port only).
    pub ascii_off_both_ports: bool,
}

/// Runs the golf-cart configuration (`docs/protocols.md#54-the-golf-cart-configuration`).
pub fn configure_sensor(
    d: &mut Dialogue<'_>,
    cfg: &SensorSection,
) -> Result<ConfigureReport, DialogueError> {
    d.request(&Command::AsyncOutput(false))?;
    let result = configure_paused(d, cfg);
    // Resume in any case, so a failed configuration leaves the sensor streaming what it had.
    let resumed = d.request(&Command::AsyncOutput(true));
    let report = result?;
    resumed?;
    Ok(report)
}

fn configure_paused(
    d: &mut Dialogue<'_>,
    cfg: &SensorSection,
) -> Result<ConfigureReport, DialogueError> {
    let model = match d.request(&Command::ReadRegister(1)) {
        Ok(Reply::ReadRegister { values, .. }) => values.first().cloned(),
        Ok(_) => None,
        Err(e) => {
            tracing::warn!(error = %e, "cannot read the model register");
            None
        }
    };
    let imu_rate_hz = match cfg.imu_rate_hz {
        0 if model.as_deref().is_some_and(|m| m.starts_with("VN-300")) => 400,
        0 if model.is_some() => 800,
        0 => 400,
        r => r,
    };
    // ASCII output off on both ports; firmware without the port argument gets the short form.
    let both = d
        .write_register(6, "0,1")
        .and_then(|_| d.write_register(6, "0,2"));
    let ascii_off_both_ports = match both {
        Ok(()) => true,
        Err(DialogueError::Sensor { error, .. }) => {
            tracing::warn!(%error, "ASCII output off per port refused; using the current port only");
            d.write_register(6, "0")?;
            false
        }
        Err(e) => return Err(e),
    };
    let outputs = golf_cart_outputs(cfg.sensor_port, imu_rate_hz, cfg.imu_output_hz).to_vec();
    for o in &outputs {
        d.write_register(o.register(), &o.register_value())?;
    }
    if cfg.save {
        d.request(&Command::WriteSettings)?;
    }
    Ok(ConfigureReport {
        model,
        imu_rate_hz,
        outputs,
        ascii_off_both_ports,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    /// A scripted sensor: answers each command line with the reply `answer` gives.
    struct FakeSensor {
        inbox: VecDeque<u8>,
        sent: Vec<String>,
        answer: fn(&str) -> Option<String>,
    }

    impl Link for FakeSensor {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            let n = buf.len().min(self.inbox.len()).min(7); // small chunks
            for b in buf.iter_mut().take(n) {
                *b = self.inbox.pop_front().unwrap();
            }
            Ok(n)
        }
        fn write_all(&mut self, data: &[u8]) -> io::Result<()> {
            let line = String::from_utf8_lossy(data).trim_end().to_string();
            self.sent.push(line.clone());
            // Binary noise before the reply, as while streaming.
            self.inbox.extend([0xFA, 0x01, 0x09, 0x00, 0x12]);
            if let Some(r) = (self.answer)(&line) {
                self.inbox.extend(r.bytes());
            }
            Ok(())
        }
    }

    fn echo(line: &str) -> Option<String> {
        let body = &line[1..line.find('*').unwrap()];
        let reply = if body == "VNRRG,01" {
            "VNRRG,01,VN-300-SMD".to_string()
        } else {
            body.to_string()
        };
        Some(trolley_vn300_proto::ascii::build(&reply, Checksum::Xor8))
    }

    #[test]
    fn writes_the_spec_sequence_and_checks_echoes() {
        let mut s = FakeSensor {
            inbox: VecDeque::new(),
            sent: vec![],
            answer: echo,
        };
        let mut f = Framer::new();
        let mut d = Dialogue::new(&mut s, &mut f, Duration::from_millis(200), 3);
        let r = configure_sensor(&mut d, &SensorSection::default()).unwrap();
        assert_eq!(r.imu_rate_hz, 400);
        assert!(r.ascii_off_both_ports);
        assert_eq!(
            s.sent,
            [
                "$VNASY,0*4F",
                "$VNRRG,01*72",
                "$VNWRG,06,0,1*71",
                "$VNWRG,06,0,2*72",
                "$VNWRG,75,1,4,05,0003,06DC*5A",
                "$VNWRG,76,1,8,31,0003,0146,061B*09",
                "$VNWRG,77,1,80,49,0003,36BE,003A*31",
                "$VNASY,1*4E",
            ]
        );
    }

    #[test]
    fn vnerr_is_reported_with_meaning_and_output_resumed() {
        fn refuse_bo2(line: &str) -> Option<String> {
            if line.starts_with("$VNWRG,76") {
                return Some("$VNERR,0C*02\r\n".into());
            }
            echo(line)
        }
        let mut s = FakeSensor {
            inbox: VecDeque::new(),
            sent: vec![],
            answer: refuse_bo2,
        };
        let mut f = Framer::new();
        let mut d = Dialogue::new(&mut s, &mut f, Duration::from_millis(200), 3);
        let e = configure_sensor(&mut d, &SensorSection::default()).unwrap_err();
        assert!(e.to_string().contains("insufficient baud rate"), "{e}");
        assert_eq!(
            s.sent.last().unwrap(),
            "$VNASY,1*4E",
            "output resumed after the failure"
        );
    }

    #[test]
    fn silence_is_retried_then_reported() {
        let mut s = FakeSensor {
            inbox: VecDeque::new(),
            sent: vec![],
            answer: |_| None,
        };
        let mut f = Framer::new();
        let mut d = Dialogue::new(&mut s, &mut f, Duration::from_millis(20), 3);
        let e = d.request(&Command::AsyncOutput(false)).unwrap_err();
        assert!(matches!(e, DialogueError::NoReply(_)));
        assert_eq!(s.sent.len(), 3);
    }

    #[test]
    fn per_port_refusal_falls_back_to_the_short_form() {
        fn no_port_arg(line: &str) -> Option<String> {
            if line.starts_with("$VNWRG,06,0,") {
                return Some("$VNERR,06*77\r\n".into());
            }
            echo(line)
        }
        let mut s = FakeSensor {
            inbox: VecDeque::new(),
            sent: vec![],
            answer: no_port_arg,
        };
        let mut f = Framer::new();
        let mut d = Dialogue::new(&mut s, &mut f, Duration::from_millis(200), 3);
        let r = configure_sensor(&mut d, &SensorSection::default()).unwrap();
        assert!(!r.ascii_off_both_ports);
        assert!(s.sent.contains(&"$VNWRG,06,0*6C".to_string()));
    }
}
