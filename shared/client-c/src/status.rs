//! Status codes, the thread-local last error, and the panic guard around every entry point.

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Success.
pub const TROLLEY_OK: i32 = 0;
/// `wait`: no sample arrived within the timeout.
pub const TROLLEY_TIMEOUT: i32 = 1;
/// `latest` / `try_next`: no sample (yet).
pub const TROLLEY_NO_DATA: i32 = 2;
/// A null pointer, a bad string, an unknown topic, or a buffer of the wrong size.
pub const TROLLEY_E_ARGUMENT: i32 = -1;
/// The bus belongs to another user (iceoryx2's files are owner-only): run as that user.
pub const TROLLEY_E_PERMISSION: i32 = -2;
/// iceoryx2 failed (the message says what was being done and why).
pub const TROLLEY_E_BUS: i32 = -3;
/// A bug in the library (a caught panic); the message says where.
pub const TROLLEY_E_INTERNAL: i32 = -4;

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// Records `message` as this thread's last error and returns `status`.
pub(crate) fn fail(status: i32, message: impl std::fmt::Display) -> i32 {
    let text = message.to_string().replace('\0', " ");
    LAST_ERROR.with(|e| *e.borrow_mut() = CString::new(text).unwrap_or_default());
    status
}

/// The status of a client-library error.
pub(crate) fn bus_failure(e: &trolley_client::Error) -> i32 {
    let status = if e.is_permission_denied() {
        TROLLEY_E_PERMISSION
    } else {
        TROLLEY_E_BUS
    };
    fail(status, e)
}

/// Runs an entry point, turning a panic into [`TROLLEY_E_INTERNAL`].
pub(crate) fn guard(f: impl FnOnce() -> i32) -> i32 {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(status) => status,
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            fail(TROLLEY_E_INTERNAL, format!("internal error: {what}"))
        }
    }
}

/// A borrowed C string as UTF-8, or the argument error.
///
/// # Safety
/// `s` is null or points to a NUL-terminated string valid for the call.
pub(crate) unsafe fn str_arg<'a>(s: *const c_char, what: &str) -> Result<&'a str, i32> {
    if s.is_null() {
        return Err(fail(TROLLEY_E_ARGUMENT, format!("{what} is NULL")));
    }
    // SAFETY: non-null and NUL-terminated by the caller's contract.
    unsafe { CStr::from_ptr(s) }
        .to_str()
        .map_err(|_| fail(TROLLEY_E_ARGUMENT, format!("{what} is not UTF-8")))
}

/// The last error of the calling thread, or `""`: valid until the next failing call on this
/// thread. Never NULL.
#[unsafe(no_mangle)]
pub extern "C" fn trolley_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// The name of a status code (`"TROLLEY_TIMEOUT"`), or `"unknown status"`. Never NULL.
#[unsafe(no_mangle)]
pub extern "C" fn trolley_status_name(status: i32) -> *const c_char {
    let name: &'static CStr = match status {
        TROLLEY_OK => c"TROLLEY_OK",
        TROLLEY_TIMEOUT => c"TROLLEY_TIMEOUT",
        TROLLEY_NO_DATA => c"TROLLEY_NO_DATA",
        TROLLEY_E_ARGUMENT => c"TROLLEY_E_ARGUMENT",
        TROLLEY_E_PERMISSION => c"TROLLEY_E_PERMISSION",
        TROLLEY_E_BUS => c"TROLLEY_E_BUS",
        TROLLEY_E_INTERNAL => c"TROLLEY_E_INTERNAL",
        _ => c"unknown status",
    };
    name.as_ptr()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_an_internal_error_with_its_message() {
        let status = guard(|| panic!("boom"));
        assert_eq!(status, TROLLEY_E_INTERNAL);
        // SAFETY: trolley_last_error never returns NULL and the string lives until the next
        // failure on this thread.
        let msg = unsafe { CStr::from_ptr(trolley_last_error()) };
        assert_eq!(msg.to_str().unwrap(), "internal error: boom");
    }

    #[test]
    fn errors_are_per_thread() {
        fail(TROLLEY_E_BUS, "mine");
        std::thread::spawn(|| {
            // SAFETY: as above.
            let msg = unsafe { CStr::from_ptr(trolley_last_error()) };
            assert_eq!(msg.to_bytes(), b"");
        })
        .join()
        .unwrap();
        // SAFETY: as above.
        let msg = unsafe { CStr::from_ptr(trolley_last_error()) };
        assert_eq!(msg.to_bytes(), b"mine");
    }
}
