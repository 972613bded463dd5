//! Pseudo-terminal pairs: the driver opens the slave by a stable symlink (like
//! udev's `/dev/vectornav`), the simulator or a test plays the device on the master.

use std::fs::File;
use std::os::fd::{FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};

/// A pty whose slave is reachable through `link`.
pub struct Pty {
    /// The master side (the device's end).
    pub master: File,
    /// The slave's real path (`/dev/pts/N`).
    pub slave_path: PathBuf,
}

impl Pty {
    /// Opens a pty pair in raw mode and points `link` at its slave.
    pub fn open(link: &Path) -> Pty {
        let (mut master, mut slave) = (-1, -1);
        let mut name = [0 as libc::c_char; 128];
        // SAFETY: openpty writes two fds and the slave name into the buffers we own.
        let rc = unsafe {
            libc::openpty(
                &mut master,
                &mut slave,
                name.as_mut_ptr(),
                std::ptr::null(),
                std::ptr::null(),
            )
        };
        assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
        // openpty does not set close-on-exec: without it every child we spawn (the driver
        // under test!) inherits the master and the line never hangs up.
        for fd in [master, slave] {
            // SAFETY: fcntl on descriptors we own.
            unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) };
        }
        // SAFETY: termios is plain data; tcgetattr/cfmakeraw/tcsetattr on the slave fd we own.
        unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            libc::tcgetattr(slave, &mut t);
            libc::cfmakeraw(&mut t);
            libc::tcsetattr(slave, libc::TCSANOW, &t);
        }
        // SAFETY: the name is NUL-terminated by openpty.
        let slave_path = PathBuf::from(
            unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
                .to_str()
                .unwrap(),
        );
        // The driver opens the slave by path; our own slave fd is closed so that closing the
        // master really hangs the line up.
        // SAFETY: we own both fds.
        drop(unsafe { OwnedFd::from_raw_fd(slave) });
        // SAFETY: `master` is an open descriptor that nothing else owns.
        let master = unsafe { File::from_raw_fd(master) };
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(&slave_path, link).unwrap();
        Pty { master, slave_path }
    }
}

/// Waits up to `ms` milliseconds for `f` to become readable.
pub fn readable(f: &File, ms: i32) -> bool {
    use std::os::fd::AsRawFd;
    let mut p = libc::pollfd {
        fd: f.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd on a descriptor the caller owns.
    let r = unsafe { libc::poll(&mut p, 1, ms) };
    r > 0 && p.revents & libc::POLLIN != 0
}
