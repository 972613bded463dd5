//! The repository's vendored test data (`testdata/`, provenance and licences in its README):
//! real captures, reference decodes and datasets that the tests use as golden inputs.
//!
//! A test asks for a file by its path below `testdata/`; a missing file is a test failure with
//! a message naming it, never a skip.
//!
//! ```
//! let bag = trolley_testdata::path("datasets/robot_localization/test1.bag");
//! assert!(bag.is_file());
//! ```

use std::path::PathBuf;

/// The `testdata/` folder.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The file or folder `rel` below `testdata/`. Panics (failing the test) when it is missing.
pub fn path(rel: &str) -> PathBuf {
    let p = root().join(rel);
    assert!(
        p.exists(),
        "test data {} is missing: it is vendored in the repository (testdata/README.md); restore it with git",
        p.display()
    );
    p
}

/// The bytes of the file `rel` below `testdata/`.
pub fn read(rel: &str) -> Vec<u8> {
    let p = path(rel);
    std::fs::read(&p).unwrap_or_else(|e| panic!("test data {}: {e}", p.display()))
}

/// The text of the file `rel` below `testdata/`.
pub fn read_to_string(rel: &str) -> String {
    let p = path(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("test data {}: {e}", p.display()))
}

#[cfg(test)]
mod tests {
    #[test]
    #[should_panic(expected = "is missing")]
    fn a_missing_file_fails_loudly() {
        super::path("no/such/file");
    }
}
