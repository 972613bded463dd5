//! TOML in, typed configuration out: every key optional (the type's `Default` fills it), unknown
//! keys and wrong types refused with the line and the dotted key.

use crate::ConfigError;
use std::path::Path;

/// Reads the configuration at `path`, or the defaults without one.
pub fn load<T: serde::de::DeserializeOwned + Default>(
    path: Option<&Path>,
) -> Result<T, ConfigError> {
    let Some(path) = path else {
        return Ok(T::default());
    };
    let text = read_bounded(path, MAX_TEXT_BYTES).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text).map_err(|e| e.in_file(path))
}

/// The most a configuration or scenario file may hold, bytes (ours are a few KiB).
pub const MAX_TEXT_BYTES: u64 = 4 << 20;

/// The text of the file at `path`, read once (a FIFO or a process substitution too) and at
/// most `limit` bytes: a larger file (`/dev/zero`, a capture given by mistake) or one that is
/// not UTF-8 is an error that says so, before it fills the memory.
pub fn read_bounded(path: &Path, limit: u64) -> std::io::Result<String> {
    use std::io::Read;
    let f = std::fs::File::open(path)?;
    if f.metadata()?.is_dir() {
        return Err(std::io::Error::other("a directory, not a file"));
    }
    let mut bytes = Vec::new();
    f.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::FileTooLarge,
            format!(
                "larger than {} KiB: not a text file of settings",
                limit >> 10
            ),
        ));
    }
    String::from_utf8(bytes)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8 text"))
}

/// Parses TOML text into `T`, with a one-line error naming the offending key
/// (`line 2: serial.baud: invalid type: …`).
pub fn parse<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        // toml's messages span several lines with a source excerpt; keep the essence on one.
        let message = e.message().trim().replace('\n', " ");
        let (line, key) = match e.span() {
            Some(span) => (
                Some(text[..span.start].matches('\n').count() + 1),
                key_at(text, span.start),
            ),
            None => (None, None),
        };
        ConfigError::Parse {
            path: None,
            line,
            key,
            message,
        }
    })
}

/// The dotted key (`section.key`) of the line holding byte `offset`, or the section header.
fn key_at(text: &str, offset: usize) -> Option<String> {
    let start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let end = text[offset..].find('\n').map_or(text.len(), |i| offset + i);
    let line = text[start..end].trim();
    if line.starts_with('[') {
        return Some(
            line.trim_matches(|c| c == '[' || c == ']')
                .trim()
                .to_string(),
        );
    }
    let key = line.split('=').next()?.trim().trim_matches('"');
    if key.is_empty() {
        return None;
    }
    let section = text[..start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    Some(match section {
        Some(s) => format!("{s}.{key}"),
        None => key.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct File {
        serial: Serial,
    }

    #[derive(Debug, Default, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Serial {
        baud: u32,
    }

    #[test]
    fn errors_name_the_line_and_the_dotted_key() {
        let e = parse::<File>("# x\n[serial]\nbaud = \"fast\"\n").unwrap_err();
        assert_eq!(e.key(), Some("serial.baud"));
        let s = e.to_string();
        assert!(s.starts_with("line 3: serial.baud: "), "{s}");
        assert_eq!(s.lines().count(), 1);
        let e = parse::<File>("[serial]\nbuad = 1\n").unwrap_err();
        assert!(e.to_string().contains("buad"), "{e}");
        let e = parse::<File>("[nope]\n").unwrap_err();
        assert!(e.to_string().contains("nope"), "{e}");
    }

    #[test]
    fn keys_carry_their_section_and_an_empty_file_gives_the_defaults() {
        assert_eq!(
            key_at("[a]\nx = 1\n[serial]\nbaud = \"fast\"\n", 23).as_deref(),
            Some("serial.baud")
        );
        assert_eq!(key_at("[nope]\n", 1).as_deref(), Some("nope"));
        assert_eq!(parse::<File>("").unwrap().serial.baud, 0);
        let e = parse::<File>("[serial]\nbaud = 5\nbuad = 7\n").unwrap_err();
        assert!(e.to_string().contains("line 3"), "{e}");
    }

    #[test]
    fn a_missing_file_names_it_and_no_file_gives_the_defaults() {
        let e = load::<File>(Some(Path::new("/no/such/trolley.toml"))).unwrap_err();
        assert!(e.to_string().starts_with("/no/such/trolley.toml: "), "{e}");
        assert!(
            std::error::Error::source(&e).is_some(),
            "the io::Error is the cause"
        );
        assert_eq!(load::<File>(None).unwrap().serial.baud, 0);
    }
}
