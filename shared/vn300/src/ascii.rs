//! The ASCII command protocol: `$VN<CMD>[,params]*<checksum>\r\n`
//! (`docs/protocols.md#4-vn-300-ascii-protocol`).

use crate::crc::{crc16, xor8};
use crate::fields::Group;
use std::fmt;

/// How a line is (or is to be) checksummed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Checksum {
    /// `*XX`: XOR of the bytes between `$` and `*`, two hex digits.
    Xor8,
    /// `*XXXX`: CRC16 (XMODEM) of the same bytes, four hex digits.
    Crc16,
    /// `*XX` literally: the sensor skips the check (commands only).
    Bypass,
    /// No `*` at all.
    None,
}

/// Why a line is not a valid ASCII message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AsciiError {
    /// Not `$VN…`.
    NotVn,
    /// The checksum field is neither 2 nor 4 hex digits.
    MalformedChecksum,
    /// The checksum does not match: (expected, found).
    Mismatch(String, String),
}

impl fmt::Display for AsciiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AsciiError::NotVn => write!(f, "not a $VN line"),
            AsciiError::MalformedChecksum => write!(f, "malformed checksum"),
            AsciiError::Mismatch(e, g) => write!(f, "checksum {g} wrong, expected {e}"),
        }
    }
}

impl std::error::Error for AsciiError {}

/// Splits `$BODY*CS` into (body, checksum text); `cs` is `None` without `*`.
fn split(line: &[u8]) -> Result<(&[u8], Option<&[u8]>), AsciiError> {
    if !line.starts_with(b"$VN") {
        return Err(AsciiError::NotVn);
    }
    match line.iter().rposition(|&c| c == b'*') {
        Some(star) => Ok((&line[1..star], Some(&line[star + 1..]))),
        None => Ok((&line[1..], None)),
    }
}

/// Checks a line (without `\r\n`): decides XOR8/CRC16 by the number of hex digits, as the
/// sensor's own parser does; returns which checksum it carried.
pub fn verify_line(line: &[u8]) -> Result<Checksum, AsciiError> {
    let (body, cs) = split(line)?;
    let Some(cs) = cs else {
        return Ok(Checksum::None);
    };
    if cs == b"XX" {
        return Ok(Checksum::Bypass);
    }
    let text = std::str::from_utf8(cs).map_err(|_| AsciiError::MalformedChecksum)?;
    let value = u16::from_str_radix(text, 16).map_err(|_| AsciiError::MalformedChecksum)?;
    let (kind, expected) = match cs.len() {
        2 => (Checksum::Xor8, xor8(body) as u16),
        4 => (Checksum::Crc16, crc16(body)),
        _ => return Err(AsciiError::MalformedChecksum),
    };
    if value == expected {
        Ok(kind)
    } else {
        let width = cs.len();
        Err(AsciiError::Mismatch(
            format!("{expected:0width$X}"),
            text.to_string(),
        ))
    }
}

/// Builds a complete command line, `\r\n` included, from its body (`VNRRG,05`).
pub fn build(body: &str, checksum: Checksum) -> String {
    match checksum {
        Checksum::Xor8 => format!("${body}*{:02X}\r\n", xor8(body.as_bytes())),
        Checksum::Crc16 => format!("${body}*{:04X}\r\n", crc16(body.as_bytes())),
        Checksum::Bypass => format!("${body}*XX\r\n"),
        Checksum::None => format!("${body}\r\n"),
    }
}

/// The commands the driver sends.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Command {
    /// `VNRRG,<id>`: read a register.
    ReadRegister(u8),
    /// `VNWRG,<id>,<values>`: write a register.
    WriteRegister(u8, String),
    /// `VNASY,0` / `VNASY,1`: pause / resume asynchronous output.
    AsyncOutput(bool),
    /// `VNWNV`: save the registers to flash.
    WriteSettings,
    /// `VNRST`: reset.
    Reset,
    /// `VNRFS`: restore factory settings.
    RestoreFactory,
}

impl Command {
    /// The body between `$` and `*`.
    pub fn body(&self) -> String {
        match self {
            Command::ReadRegister(id) => format!("VNRRG,{id:02}"),
            Command::WriteRegister(id, v) => format!("VNWRG,{id:02},{v}"),
            Command::AsyncOutput(on) => format!("VNASY,{}", *on as u8),
            Command::WriteSettings => "VNWNV".into(),
            Command::Reset => "VNRST".into(),
            Command::RestoreFactory => "VNRFS".into(),
        }
    }

    /// The complete line with checksum and `\r\n`.
    pub fn to_line(&self, checksum: Checksum) -> String {
        build(&self.body(), checksum)
    }

    /// True when `reply` answers this command (matched by command and numeric register id).
    pub fn is_answered_by(&self, reply: &Reply) -> bool {
        match (self, reply) {
            (_, Reply::Error(_)) => true,
            (Command::ReadRegister(id), Reply::ReadRegister { id: r, .. }) => id == r,
            (Command::WriteRegister(id, _), Reply::WriteRegister { id: r, .. }) => id == r,
            (Command::AsyncOutput(_), Reply::Other { command, .. }) => command == "VNASY",
            (Command::WriteSettings, Reply::Other { command, .. }) => command == "VNWNV",
            (Command::Reset, Reply::Other { command, .. }) => command == "VNRST",
            (Command::RestoreFactory, Reply::Other { command, .. }) => command == "VNRFS",
            _ => false,
        }
    }
}

/// A `$VNERR` code with its meaning (the code is hexadecimal on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VnError(pub u8);

impl VnError {
    /// What the code means (VN-200 UM004 §4.5, SDK `Errors.hpp`).
    pub fn meaning(self) -> &'static str {
        match self.0 {
            1 => "hard fault (the sensor restarts within 50 ms)",
            2 => "serial input buffer overflow (256 characters)",
            3 => "invalid checksum",
            4 => "invalid command",
            5 => "not enough parameters",
            6 => "too many parameters",
            7 => "invalid parameter",
            8 => "invalid register",
            9 => "unauthorized access (read-only register)",
            10 => "watchdog reset",
            11 => "output buffer overflow (2048 characters)",
            12 => "insufficient baud rate for the requested output",
            255 => "error buffer overflow",
            _ => "unknown error code",
        }
    }
}

impl fmt::Display for VnError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "VNERR {} (0x{:02X}): {}", self.0, self.0, self.meaning())
    }
}

/// A parsed ASCII message from the sensor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reply {
    /// `$VNRRG,<id>,<values…>`.
    ReadRegister {
        /// Register id.
        id: u8,
        /// The values, as text.
        values: Vec<String>,
    },
    /// `$VNWRG,<id>,<values…>` (the echo of a write).
    WriteRegister {
        /// Register id.
        id: u8,
        /// The values, as text.
        values: Vec<String>,
    },
    /// `$VNERR,<hex code>`.
    Error(VnError),
    /// Anything else: asynchronous output (`VNINS`, `VNYMR`, …) or a command echo (`VNASY`).
    Other {
        /// `VNINS`, `VNASY`, …
        command: String,
        /// The comma-separated parameters.
        params: Vec<String>,
    },
}

/// Parses a checked line (as delivered by the framer, without `\r\n`).
pub fn parse_reply(line: &[u8]) -> Result<Reply, AsciiError> {
    verify_line(line)?;
    let (body, _) = split(line)?;
    let text = String::from_utf8_lossy(body);
    let mut parts = text.split(',');
    let command = parts.next().unwrap_or_default().to_string();
    let params: Vec<String> = parts.map(str::to_string).collect();
    let id = || params.first().and_then(|s| s.trim().parse::<u8>().ok());
    Ok(match command.as_str() {
        "VNRRG" | "VNWRG" if id().is_some() => {
            let reg = id().unwrap_or_default();
            let values = params[1..].to_vec();
            if command == "VNRRG" {
                Reply::ReadRegister { id: reg, values }
            } else {
                Reply::WriteRegister { id: reg, values }
            }
        }
        "VNERR" => {
            let code = params
                .first()
                .and_then(|s| u8::from_str_radix(s.trim(), 16).ok())
                .ok_or(AsciiError::MalformedChecksum)?;
            Reply::Error(VnError(code))
        }
        _ => Reply::Other { command, params },
    })
}

/// One binary output message (registers 75, 76, 77): which fields, on which port, how often.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BinaryOutput {
    /// 1, 2 or 3 (register 75, 76, 77).
    pub message: u8,
    /// Serial port bit mask: 1 port 1, 2 port 2, 3 both; 0 off.
    pub async_mode: u8,
    /// Output rate = ImuRate / rate_divisor.
    pub rate_divisor: u16,
    /// Groups with field masks (bit n = field n; extension fields 16+).
    pub groups: Vec<(Group, u32)>,
}

impl BinaryOutput {
    /// A message at `rate_hz` on `port` (1 or 2), for a sensor whose IMU runs at `imu_rate_hz`.
    pub fn new(message: u8, port: u8, imu_rate_hz: u32, rate_hz: u32) -> Self {
        BinaryOutput {
            message,
            async_mode: port,
            rate_divisor: (imu_rate_hz / rate_hz.max(1)).max(1) as u16,
            groups: Vec::new(),
        }
    }

    /// Adds fields of a group.
    pub fn with(mut self, group: Group, fields: &[u8]) -> Self {
        let mask = fields.iter().fold(0u32, |m, f| m | 1 << f);
        match self.groups.iter_mut().find(|(g, _)| *g == group) {
            Some((_, m)) => *m |= mask,
            None => self.groups.push((group, mask)),
        }
        self.groups.sort_by_key(|(g, _)| g.index());
        self
    }

    /// The register id (75, 76, 77).
    pub fn register(&self) -> u8 {
        74 + self.message
    }

    /// The register value: `AsyncMode,RateDivisor,OutputGroup[,…],GroupField[,ext]…`.
    pub fn register_value(&self) -> String {
        let header = crate::packet::header_for(&self.groups);
        let n_group_bytes = header
            .iter()
            .position(|b| b & 0x80 == 0)
            .map_or(1, |i| i + 1);
        let mut parts = vec![
            format!("{:X}", self.async_mode),
            self.rate_divisor.to_string(),
        ];
        parts.extend(header[..n_group_bytes].iter().map(|b| format!("{b:02X}")));
        parts.extend(
            header[n_group_bytes..]
                .chunks(2)
                .map(|w| format!("{:04X}", u16::from_le_bytes([w[0], w[1]]))),
        );
        parts.join(",")
    }

    /// The write command for this message.
    pub fn command(&self) -> Command {
        Command::WriteRegister(self.register(), self.register_value())
    }

    /// The header bytes (sync, group bytes, field words) of the packets it produces.
    pub fn packet_header(&self) -> Vec<u8> {
        let mut h = vec![crate::packet::SYNC];
        h.extend(crate::packet::header_for(&self.groups));
        h
    }
}

/// The golf cart's configuration (`docs/protocols.md#54-the-golf-cart-configuration`): BO1 IMU at 100 Hz, BO2 attitude+INS at 50 Hz,
/// BO3 both GNSS receivers at 5 Hz, on serial `port`, for a sensor at `imu_rate_hz`
/// (400 on a VN-300, 800 on a VN-310). `imu_hz` may raise BO1 (≥ 50 Hz).
pub fn golf_cart_outputs(port: u8, imu_rate_hz: u32, imu_hz: u32) -> [BinaryOutput; 3] {
    [
        BinaryOutput::new(1, port, imu_rate_hz, imu_hz)
            .with(Group::Common, &[0, 1])
            .with(Group::Imu, &[2, 3, 4, 6, 7, 9, 10]),
        BinaryOutput::new(2, port, imu_rate_hz, 50)
            .with(Group::Common, &[0, 1])
            .with(Group::Attitude, &[1, 2, 6, 8])
            .with(Group::Ins, &[0, 1, 3, 4, 9, 10]),
        BinaryOutput::new(3, port, imu_rate_hz, 5)
            .with(Group::Common, &[0, 1])
            .with(Group::Gnss1, &[1, 2, 3, 4, 5, 7, 9, 10, 12, 13])
            .with(Group::Gnss2, &[1, 3, 4, 5]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn golf_cart_commands_match_the_spec_exactly() {
        let [bo1, bo2, bo3] = golf_cart_outputs(1, 400, 100);
        assert_eq!(
            bo1.command().to_line(Checksum::Xor8),
            "$VNWRG,75,1,4,05,0003,06DC*5A\r\n"
        );
        assert_eq!(
            bo2.command().to_line(Checksum::Xor8),
            "$VNWRG,76,1,8,31,0003,0146,061B*09\r\n"
        );
        assert_eq!(
            bo3.command().to_line(Checksum::Xor8),
            "$VNWRG,77,1,80,49,0003,36BE,003A*31\r\n"
        );
        assert_eq!(bo1.packet_header(), [0xFA, 0x05, 0x03, 0x00, 0xDC, 0x06]);
        assert_eq!(
            bo3.packet_header(),
            [0xFA, 0x49, 0x03, 0x00, 0xBE, 0x36, 0x3A, 0x00]
        );
    }

    #[test]
    fn other_spec_commands() {
        assert_eq!(
            Command::AsyncOutput(false).to_line(Checksum::Xor8),
            "$VNASY,0*4F\r\n"
        );
        assert_eq!(
            Command::AsyncOutput(true).to_line(Checksum::Xor8),
            "$VNASY,1*4E\r\n"
        );
        assert_eq!(
            Command::WriteSettings.to_line(Checksum::Xor8),
            "$VNWNV*57\r\n"
        );
        assert_eq!(Command::Reset.to_line(Checksum::Xor8), "$VNRST*4D\r\n");
        assert_eq!(
            build("VNWRG,06,0,1", Checksum::Xor8),
            "$VNWRG,06,0,1*71\r\n"
        );
        assert_eq!(
            build("VNRRG,06,1,1", Checksum::Crc16),
            "$VNRRG,06,1,1*0865\r\n"
        );
    }

    #[test]
    fn extension_words_in_register_value() {
        let bo = BinaryOutput::new(1, 1, 400, 5).with(Group::Gnss1, &[4, 5, 17]);
        assert_eq!(bo.register_value(), "1,80,08,8030,0002");
    }

    #[test]
    fn errors_are_hex_with_meaning() {
        let r = parse_reply(b"$VNERR,0C*02").unwrap();
        assert_eq!(r, Reply::Error(VnError(12)));
        assert!(VnError(12).to_string().contains("insufficient baud rate"));
    }

    #[test]
    fn replies_match_commands_numerically() {
        let r = parse_reply(b"$VNRRG,5,9600*65").unwrap();
        assert!(Command::ReadRegister(5).is_answered_by(&r));
        assert!(!Command::ReadRegister(6).is_answered_by(&r));
        let w = parse_reply(b"$VNWRG,5,9600*60").unwrap();
        assert!(Command::WriteRegister(5, "9600".into()).is_answered_by(&w));
    }
}
