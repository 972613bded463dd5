//! Binary packets: header parsing, the zero-copy [`PacketView`], the owned [`Packet`].

use crate::crc::crc16;
use crate::fields::{FieldSize, Group, field_size};
use crate::groups::{Attitude, Common, Gnss, Imu, Ins, Time};
use crate::wire::Reader;
use serde::Serialize;

/// Sync byte of a binary packet.
pub(crate) const SYNC: u8 = 0xFA;
/// At most this many group bytes.
const MAX_GROUP_BYTES: usize = 3;
/// At most this many field words in a header (the SDK's cap).
const MAX_FIELD_WORDS: usize = 10;

/// Why bytes are not a valid packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// The first byte is not 0xFA.
    BadSync,
    /// Fewer bytes than the header says.
    Truncated,
    /// The CRC does not match.
    BadCrc,
    /// A group bit that no table defines, or too many group bytes / field words.
    BadHeader,
    /// A field bit whose size is unknown (the packet cannot be framed).
    UnknownField {
        /// The group.
        group: Group,
        /// The field number.
        field: u8,
    },
    /// More bytes than the header says.
    TrailingBytes,
    /// Longer than [`crate::MAX_PACKET_LEN`].
    TooLong,
}

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{self:?}")
    }
}

impl std::error::Error for DecodeError {}

/// The groups of a header with their field masks (bit n = field n, extension words included).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Header {
    pub(crate) groups: [(Option<Group>, u32); 8],
    pub(crate) count: usize,
    /// Bytes from the sync byte to the first payload byte.
    pub(crate) len: usize,
}

impl Header {
    pub(crate) fn iter(&self) -> impl Iterator<Item = (Group, u32)> + '_ {
        self.groups[..self.count]
            .iter()
            .filter_map(|(g, m)| g.map(|g| (g, *m)))
    }
}

/// Result of parsing a (possibly incomplete) header or length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Parse<T> {
    /// Need more bytes to decide.
    NeedMore,
    /// Not a packet.
    Invalid(DecodeError),
    /// Parsed.
    Done(T),
}

/// Parses the header at `b[0] == SYNC`.
pub(crate) fn parse_header(b: &[u8]) -> Parse<Header> {
    let mut h = Header::default();
    let mut pos = 1;
    let mut group_bits: u32 = 0;
    for k in 0..MAX_GROUP_BYTES {
        let Some(&byte) = b.get(pos) else {
            return Parse::NeedMore;
        };
        pos += 1;
        group_bits |= ((byte & 0x7F) as u32) << (8 * k);
        if byte & 0x80 == 0 {
            // An extension byte announcing no group is not how a sensor writes a header (nor
            // how `encode` does): refused, so that every packet that decodes encodes back to
            // its own bytes.
            if k > 0 && byte == 0 {
                return Parse::Invalid(DecodeError::BadHeader);
            }
            break;
        }
        if k == MAX_GROUP_BYTES - 1 {
            return Parse::Invalid(DecodeError::BadHeader);
        }
    }
    let mut words = 0;
    for index in 0..24u8 {
        if group_bits & (1 << index) == 0 {
            continue;
        }
        let Some(group) = Group::from_index(index) else {
            return Parse::Invalid(DecodeError::BadHeader);
        };
        let mut mask = 0u32;
        for k in 0.. {
            let Some(w) = b.get(pos..pos + 2) else {
                return Parse::NeedMore;
            };
            pos += 2;
            words += 1;
            let word = u16::from_le_bytes([w[0], w[1]]);
            if words > MAX_FIELD_WORDS || k >= 2 {
                return Parse::Invalid(DecodeError::BadHeader);
            }
            mask |= ((word & 0x7FFF) as u32) << (16 * k);
            if word & 0x8000 == 0 {
                // The same for an extension word announcing no field.
                if k > 0 && word == 0 {
                    return Parse::Invalid(DecodeError::BadHeader);
                }
                break;
            }
        }
        if let Some(field) =
            (0..32u8).find(|f| mask & (1 << f) != 0 && field_size(group, *f).is_none())
        {
            return Parse::Invalid(DecodeError::UnknownField { group, field });
        }
        h.groups[h.count] = (Some(group), mask);
        h.count += 1;
    }
    h.len = pos;
    Parse::Done(h)
}

/// Computes the payload length of `header`, reading variable-size counts from `payload` (the
/// bytes after the header buffered so far).
pub(crate) fn payload_len(header: &Header, payload: &[u8]) -> Parse<usize> {
    let mut len = 0usize;
    for (group, mask) in header.iter() {
        let mut m = mask;
        while m != 0 {
            let field = m.trailing_zeros() as u8;
            m &= m - 1;
            let size = field_size(group, field).expect("checked by parse_header");
            // A fixed-size field's length needs none of its bytes; a variable one needs its
            // count. (Waiting for every byte before the count made a packet arriving a byte at
            // a time cost a header parse per byte: quadratic.)
            len += match size {
                FieldSize::Fixed(n) => n,
                _ if len + size.prefix_len() > payload.len() => return Parse::NeedMore,
                _ => size.len(&payload[len..]),
            };
            if len > crate::MAX_PACKET_LEN {
                return Parse::Invalid(DecodeError::TooLong);
            }
        }
    }
    Parse::Done(len)
}

/// One field of a packet, undecoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldRef<'a> {
    /// The group.
    pub group: Group,
    /// The field number (bit-15 extensions numbered 16+).
    pub field: u8,
    /// The field's bytes.
    pub bytes: &'a [u8],
}

/// A checked packet, borrowed from the stream: the header is parsed, the CRC verified; the
/// fields are walked on demand without copying.
#[derive(Debug, Clone, Copy)]
pub struct PacketView<'a> {
    bytes: &'a [u8],
    header: Header,
}

impl<'a> PacketView<'a> {
    /// Checks `bytes` (sync byte to CRC, nothing more): header, length, CRC.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, DecodeError> {
        if bytes.first() != Some(&SYNC) {
            return Err(DecodeError::BadSync);
        }
        let header = match parse_header(bytes) {
            Parse::Done(h) => h,
            Parse::NeedMore => return Err(DecodeError::Truncated),
            Parse::Invalid(e) => return Err(e),
        };
        let payload = match payload_len(&header, &bytes[header.len..]) {
            Parse::Done(n) => n,
            Parse::NeedMore => return Err(DecodeError::Truncated),
            Parse::Invalid(e) => return Err(e),
        };
        let total = header.len + payload + 2;
        if bytes.len() < total {
            return Err(DecodeError::Truncated);
        }
        if bytes.len() > total {
            return Err(DecodeError::TrailingBytes);
        }
        if crc16(&bytes[1..]) != 0 {
            return Err(DecodeError::BadCrc);
        }
        Ok(PacketView { bytes, header })
    }

    /// A view of a frame the [`crate::Framer`] delivered: its header, length and CRC were
    /// checked there, so only the header is parsed again (cheap), without a second CRC pass.
    pub(crate) fn trusted(bytes: &'a [u8]) -> Option<Self> {
        match parse_header(bytes) {
            Parse::Done(header) => Some(PacketView { bytes, header }),
            _ => None,
        }
    }

    /// The whole packet, sync to CRC.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Sync byte, group bytes and field words.
    pub fn header_bytes(&self) -> &'a [u8] {
        &self.bytes[..self.header.len]
    }

    /// The payload (between header and CRC).
    pub fn payload(&self) -> &'a [u8] {
        &self.bytes[self.header.len..self.bytes.len() - 2]
    }

    /// The groups with their field masks.
    pub fn groups(&self) -> impl Iterator<Item = (Group, u32)> + '_ {
        self.header.iter()
    }

    /// The fields in wire order.
    pub fn fields(&self) -> impl Iterator<Item = FieldRef<'a>> + '_ {
        let payload = self.payload();
        let mut pos = 0usize;
        self.header
            .iter()
            .flat_map(|(g, mask)| {
                (0..32u8)
                    .filter(move |f| mask & (1 << f) != 0)
                    .map(move |f| (g, f))
            })
            .map(move |(group, field)| {
                let size: FieldSize = field_size(group, field).expect("checked");
                let n = size.len(&payload[pos..]);
                let r = FieldRef {
                    group,
                    field,
                    bytes: &payload[pos..pos + n],
                };
                pos += n;
                r
            })
    }

    /// Decodes every field into an owned [`Packet`].
    pub fn decode(&self) -> Result<Packet, DecodeError> {
        let mut r = Reader::new(self.payload());
        let mut p = Packet::default();
        for (group, mask) in self.header.iter() {
            let known = match group {
                Group::Common => Common::KNOWN,
                Group::Time => Time::KNOWN,
                Group::Imu => Imu::KNOWN,
                Group::Attitude => Attitude::KNOWN,
                Group::Ins => Ins::KNOWN,
                Group::Gnss1 | Group::Gnss2 | Group::Gnss3 => Gnss::KNOWN,
            };
            if mask & !known != 0 {
                let field = (mask & !known).trailing_zeros() as u8;
                return Err(DecodeError::UnknownField { group, field });
            }
            let t = DecodeError::Truncated;
            match group {
                Group::Common => p.common = Some(Common::decode(mask, &mut r).ok_or(t)?),
                Group::Time => p.time = Some(Time::decode(mask, &mut r).ok_or(t)?),
                Group::Imu => p.imu = Some(Imu::decode(mask, &mut r).ok_or(t)?),
                Group::Gnss1 => p.gnss1 = Some(Gnss::decode(mask, &mut r).ok_or(t)?),
                Group::Attitude => p.attitude = Some(Attitude::decode(mask, &mut r).ok_or(t)?),
                Group::Ins => p.ins = Some(Ins::decode(mask, &mut r).ok_or(t)?),
                Group::Gnss2 => p.gnss2 = Some(Gnss::decode(mask, &mut r).ok_or(t)?),
                Group::Gnss3 => p.gnss3 = Some(Gnss::decode(mask, &mut r).ok_or(t)?),
            }
        }
        if r.remaining() != 0 {
            return Err(DecodeError::TrailingBytes);
        }
        Ok(p)
    }
}

/// A decoded binary packet: the groups present, each with the fields present, in wire units.
/// JSON keys (serde) are those of `trolley vn300 decode`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Packet {
    /// Group 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub common: Option<Common>,
    /// Group 2.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<Time>,
    /// Group 3.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imu: Option<Imu>,
    /// Group 4.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss1: Option<Gnss>,
    /// Group 5.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attitude: Option<Attitude>,
    /// Group 6.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ins: Option<Ins>,
    /// Group 7.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss2: Option<Gnss>,
    /// GNSS3 (second group byte).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss3: Option<Gnss>,
}

impl Packet {
    /// Checks and decodes one whole packet (sync byte to CRC).
    pub fn decode(bytes: &[u8]) -> Result<Packet, DecodeError> {
        PacketView::parse(bytes)?.decode()
    }

    /// The groups present with their field masks, in wire order.
    pub fn masks(&self) -> Vec<(Group, u32)> {
        let mut v = Vec::with_capacity(8);
        macro_rules! push {
            ($f:ident, $g:expr) => {
                if let Some(x) = &self.$f {
                    v.push(($g, x.mask()));
                }
            };
        }
        push!(common, Group::Common);
        push!(time, Group::Time);
        push!(imu, Group::Imu);
        push!(gnss1, Group::Gnss1);
        push!(attitude, Group::Attitude);
        push!(ins, Group::Ins);
        push!(gnss2, Group::Gnss2);
        push!(gnss3, Group::Gnss3);
        v
    }

    /// Encodes the packet: sync, group bytes, field words (with bit-15 extensions), payload,
    /// big-endian CRC.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(256);
        self.encode_into(&mut out);
        out
    }

    /// Appends the encoded packet to `out`.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let start = out.len();
        out.push(SYNC);
        let masks = self.masks();
        out.extend_from_slice(&header_for(&masks));
        if let Some(g) = &self.common {
            g.encode(out);
        }
        if let Some(g) = &self.time {
            g.encode(out);
        }
        if let Some(g) = &self.imu {
            g.encode(out);
        }
        if let Some(g) = &self.gnss1 {
            g.encode(out);
        }
        if let Some(g) = &self.attitude {
            g.encode(out);
        }
        if let Some(g) = &self.ins {
            g.encode(out);
        }
        if let Some(g) = &self.gnss2 {
            g.encode(out);
        }
        if let Some(g) = &self.gnss3 {
            g.encode(out);
        }
        let crc = crc16(&out[start + 1..]);
        out.extend_from_slice(&crc.to_be_bytes());
    }
}

/// Group bytes and field words (after the sync byte) for the given groups and masks.
pub(crate) fn header_for(masks: &[(Group, u32)]) -> Vec<u8> {
    let mut bits = 0u32;
    for (g, _) in masks {
        bits |= 1 << g.index();
    }
    let mut out = Vec::with_capacity(16);
    let mut rest = bits;
    loop {
        let byte = (rest & 0x7F) as u8;
        rest >>= 8;
        let more = rest != 0;
        out.push(byte | if more { 0x80 } else { 0 });
        if !more {
            break;
        }
    }
    let mut sorted = masks.to_vec();
    sorted.sort_by_key(|(g, _)| g.index());
    for (_, mask) in sorted {
        let lo = (mask & 0x7FFF) as u16;
        let hi = ((mask >> 16) & 0x7FFF) as u16;
        if hi != 0 {
            out.extend_from_slice(&(lo | 0x8000).to_le_bytes());
            out.extend_from_slice(&hi.to_le_bytes());
        } else {
            out.extend_from_slice(&lo.to_le_bytes());
        }
    }
    out
}
