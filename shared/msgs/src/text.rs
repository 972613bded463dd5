//! Fixed-size, NUL-padded UTF-8 text fields (names, error messages) inside `#[repr(C)]` payloads.

/// Writes `text` into `dst`, truncated at a UTF-8 character boundary, NUL-padded.
pub fn text_to_bytes(dst: &mut [u8], text: &str) {
    let mut end = text.len().min(dst.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    dst[..end].copy_from_slice(&text.as_bytes()[..end]);
    dst[end..].fill(0);
}

/// Reads a NUL-padded text field; invalid UTF-8 is cut at the first invalid byte.
pub fn text_from_bytes(src: &[u8]) -> &str {
    let end = src.iter().position(|&b| b == 0).unwrap_or(src.len());
    match core::str::from_utf8(&src[..end]) {
        Ok(s) => s,
        Err(e) => core::str::from_utf8(&src[..e.valid_up_to()]).unwrap_or(""),
    }
}

/// serde helper: serialises a text field as a JSON string.
pub(crate) fn serialize_text<S: serde::Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(text_from_bytes(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_truncation_on_char_boundary() {
        let mut buf = [0xFFu8; 8];
        text_to_bytes(&mut buf, "abc");
        assert_eq!(text_from_bytes(&buf), "abc");
        assert_eq!(&buf[3..], &[0; 5]);
        // "ééééé" is 10 bytes; 8 fit exactly on a boundary, 7 would not.
        let mut buf7 = [0u8; 7];
        text_to_bytes(&mut buf7, "ééééé");
        assert_eq!(text_from_bytes(&buf7), "ééé");
    }

    #[test]
    fn invalid_utf8_is_cut() {
        assert_eq!(text_from_bytes(&[b'o', b'k', 0xFF, b'x']), "ok");
    }
}
