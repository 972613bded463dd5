//! How the simulated VN-300 answers ASCII commands (spec §4): writes and `$VNASY` are echoed,
//! register 1 reports a VN-300 model string, `$VNWNV`/`$VNRST` are acknowledged.

use trolley_vn300_proto::ascii::{Checksum, build};

/// The reply line (with `\r\n`) to one received command line (without `\r\n`).
pub fn reply_to(line: &str) -> Option<String> {
    let body = &line[1..line.find('*').unwrap_or(line.len())];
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
    fn replies_verify() {
        for cmd in [
            "$VNASY,0*4F",
            "$VNRRG,01*72",
            "$VNWRG,75,1,4,05,0003,06DC*5A",
            "$VNXYZ*00",
        ] {
            let r = reply_to(cmd).unwrap();
            assert!(
                trolley_vn300_proto::ascii::verify_line(r.trim_end().as_bytes()).is_ok(),
                "{r}"
            );
        }
        assert!(
            reply_to("$VNWRG,06,0,1*71")
                .unwrap()
                .starts_with("$VNWRG,06,0,1*")
        );
    }
}
