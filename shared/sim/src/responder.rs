//! How the simulated VN-300 answers ASCII commands (`docs/protocols.md#4-vn-300-ascii-protocol`): writes and `$VNASY` are echoed,
//! register 1 reports a VN-300 model string, `$VNWNV`/`$VNRST` are acknowledged.

use trolley_vn300_proto::ascii::{Checksum, build};

/// The reply line (with `\r\n`) to one received command line (without `\r\n`).
pub fn reply_to(line: &str) -> Option<String> {
    let Some(rest) = line.strip_prefix('$') else {
        return None; // not a command (noise on the line): no reply
    };
    let body = rest.split('*').next().unwrap_or_default();
    let reply = match body {
        "VNRRG,01" | "VNRRG,1" => "VNRRG,01,VN-300-SIM".to_string(),
        b if b.starts_with("VNRRG,") => format!("{b},0"),
        b if b.starts_with("VNWRG,") || b.starts_with("VNASY,") || b == "VNWNV" || b == "VNRST" => {
            b.to_string()
        }
        _ => return Some("$VNERR,04*75\r\n".into()),
    };
    Some(build(&reply, Checksum::Xor8))
}

/// True when `line` resumes asynchronous output (`$VNASY,1`).
pub fn resumes_output(line: &str) -> bool {
    line.starts_with("$VNASY,1")
}

/// True when `line` pauses asynchronous output (`$VNASY,0`).
pub fn pauses_output(line: &str) -> bool {
    line.starts_with("$VNASY,0")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_say_what_the_sensor_would() {
        use trolley_vn300_proto::ascii::{Reply, VnError, parse_reply};
        let parsed = |cmd: &str| {
            let r = reply_to(cmd).unwrap();
            assert!(r.ends_with("\r\n"), "{r:?}");
            parse_reply(r.trim_end().as_bytes()).unwrap_or_else(|e| panic!("{cmd}: {r} {e:?}"))
        };
        // An unknown command: $VNERR 4 (unknown command), checksum valid.
        assert_eq!(parsed("$VNXYZ*00"), Reply::Error(VnError(4)));
        // The model register.
        assert_eq!(
            parsed("$VNRRG,01*72"),
            Reply::ReadRegister {
                id: 1,
                values: vec!["VN-300-SIM".into()]
            }
        );
        // A write is echoed with its values.
        assert_eq!(
            parsed("$VNWRG,06,0,1*71"),
            Reply::WriteRegister {
                id: 6,
                values: vec!["0".into(), "1".into()]
            }
        );
        assert_eq!(
            parsed("$VNWRG,75,1,4,05,0003,06DC*5A"),
            Reply::WriteRegister {
                id: 75,
                values: ["1", "4", "05", "0003", "06DC"].map(String::from).to_vec()
            }
        );
        assert!(
            matches!(parsed("$VNASY,0*4F"), Reply::Other { command, .. } if command == "VNASY")
        );
        // Noise on the line gets no reply and never panics.
        for junk in ["", "*", "VNRRG,01", "\u{0}\u{ff}", "$", "$*"] {
            let _ = reply_to(junk);
        }
        assert_eq!(reply_to(""), None);
    }
}
