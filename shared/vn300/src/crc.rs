//! Checksums of the VN-300: CRC-16/XMODEM for binary packets and `*XXXX` ASCII, XOR8 for `*XX`.

/// Slice-by-8 tables for CRC-16/XMODEM (polynomial 0x1021, MSB first): `TABLES[0]` is the
/// classic byte table; `TABLES[k][i]` advances the byte `i` through `k` further zero bytes.
const TABLES: [[u16; 256]; 8] = {
    let mut t = [[0u16; 256]; 8];
    let mut i = 0;
    while i < 256 {
        let mut c = (i as u16) << 8;
        let mut b = 0;
        while b < 8 {
            c = if c & 0x8000 != 0 {
                (c << 1) ^ 0x1021
            } else {
                c << 1
            };
            b += 1;
        }
        t[0][i] = c;
        i += 1;
    }
    let mut k = 1;
    while k < 8 {
        let mut i = 0;
        while i < 256 {
            let prev = t[k - 1][i];
            t[k][i] = (prev << 8) ^ t[0][(prev >> 8) as usize];
            i += 1;
        }
        k += 1;
    }
    t
};

/// CRC-16/XMODEM (poly 0x1021, init 0, no reflection, no final XOR), continuing from `crc`.
/// Eight bytes per step (slice-by-8), then byte by byte.
#[inline]
pub fn crc16_update(mut crc: u16, data: &[u8]) -> u16 {
    let t = &TABLES;
    let mut chunks = data.chunks_exact(8);
    for c in &mut chunks {
        crc = t[7][(c[0] ^ (crc >> 8) as u8) as usize]
            ^ t[6][(c[1] ^ crc as u8) as usize]
            ^ t[5][c[2] as usize]
            ^ t[4][c[3] as usize]
            ^ t[3][c[4] as usize]
            ^ t[2][c[5] as usize]
            ^ t[1][c[6] as usize]
            ^ t[0][c[7] as usize];
    }
    for &b in chunks.remainder() {
        crc = (crc << 8) ^ t[0][((crc >> 8) as u8 ^ b) as usize];
    }
    crc
}

/// CRC-16/XMODEM of `data`. Over a packet's bytes after the sync byte *including* the
/// big-endian CRC, the result is 0.
#[inline]
pub fn crc16(data: &[u8]) -> u16 {
    crc16_update(0, data)
}

/// XOR of all bytes (the ASCII 8-bit checksum).
pub fn xor8(data: &[u8]) -> u8 {
    data.iter().fold(0, |a, b| a ^ b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// VectorNav's byte-at-a-time form (`docs/protocols.md#25-crc`), as an independent reference.
    fn crc16_vectornav(data: &[u8]) -> u16 {
        let mut crc: u16 = 0;
        for &b in data {
            crc = crc.rotate_left(8);
            crc ^= b as u16;
            crc ^= (crc & 0xFF) >> 4;
            crc ^= crc << 12;
            crc ^= (crc & 0xFF) << 5;
        }
        crc
    }

    #[test]
    fn check_value() {
        assert_eq!(crc16(b"123456789"), 0x31C3);
    }

    #[test]
    fn table_form_equals_vectornav_form() {
        let data: Vec<u8> = (0..2000u32).map(|i| (i * 7919 % 251) as u8).collect();
        for n in [0, 1, 2, 17, 255, 2000] {
            assert_eq!(crc16(&data[..n]), crc16_vectornav(&data[..n]));
        }
    }

    #[test]
    fn big_endian_crc_makes_residue_zero() {
        let body = [0x01u8, 0x09, 0x00, 1, 2, 3];
        let c = crc16(&body);
        let mut all = body.to_vec();
        all.extend_from_slice(&c.to_be_bytes());
        assert_eq!(crc16(&all), 0);
    }
}
