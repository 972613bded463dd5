//! The message layouts at run time, for bindings that mirror the structs (Python's ctypes
//! classes check themselves against these when imported).

use std::ffi::c_char;
use trolley_msgs::layout::{ALL, Layout};

fn find(name: &str) -> Option<&'static Layout> {
    ALL.iter()
        .find(|l| l.name == name || (!l.type_name.is_empty() && l.type_name == name))
}

/// The size in bytes of message struct `name` (`"Pose"` or `"trolley::Pose/v1"`), 0 if unknown.
///
/// # Safety
/// `name` is NULL or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_layout_size(name: *const c_char) -> usize {
    // SAFETY: forwarded contract.
    match unsafe { crate::status::str_arg(name, "name") } {
        Ok(n) => find(n).map_or(0, |l| l.size),
        Err(_) => 0,
    }
}

/// The byte offset of `field` in message struct `name`, or -1 if either is unknown.
///
/// # Safety
/// `name` and `field` are NULL or NUL-terminated strings.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_layout_offset(name: *const c_char, field: *const c_char) -> i64 {
    // SAFETY: forwarded contract.
    let (n, f) = unsafe {
        (
            crate::status::str_arg(name, "name"),
            crate::status::str_arg(field, "field"),
        )
    };
    let (Ok(n), Ok(f)) = (n, f) else {
        return -1;
    };
    find(n)
        .and_then(|l| l.fields.iter().find(|x| x.name == f))
        .map_or(-1, |x| x.offset as i64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookups() {
        // SAFETY: NUL-terminated literals.
        unsafe {
            assert_eq!(trolley_layout_size(c"Pose".as_ptr()), 864);
            assert_eq!(trolley_layout_size(c"trolley::Pose/v1".as_ptr()), 864);
            assert_eq!(trolley_layout_size(c"Nope".as_ptr()), 0);
            assert_eq!(
                trolley_layout_offset(c"Pose".as_ptr(), c"header".as_ptr()),
                0
            );
            assert_eq!(
                trolley_layout_offset(c"Header".as_ptr(), c"host_real_ns".as_ptr()),
                24
            );
            assert_eq!(
                trolley_layout_offset(c"Pose".as_ptr(), c"nope".as_ptr()),
                -1
            );
        }
    }
}
