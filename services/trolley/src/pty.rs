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

/// Why `link` cannot be made to point at a new pty's slave.
#[derive(Debug)]
pub enum LinkError {
    /// Something that is not a symbolic link is there (a file, a directory): never replaced.
    Occupied(PathBuf),
    /// The pty or the link could not be made (a missing directory, no permission).
    Io(PathBuf, std::io::Error),
}

impl std::fmt::Display for LinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkError::Occupied(p) => write!(
                f,
                "{}: exists and is not a symbolic link (it would be replaced; name a new path)",
                p.display()
            ),
            LinkError::Io(p, e) => write!(f, "{}: {e}", p.display()),
        }
    }
}

impl std::error::Error for LinkError {}

impl Pty {
    /// Opens a pty pair in raw mode and points `link` at its slave; a symbolic link already
    /// there (an earlier run's) is replaced, anything else is refused.
    pub fn open(link: &Path) -> Result<Pty, LinkError> {
        let io = |e: std::io::Error| LinkError::Io(link.to_path_buf(), e);
        match std::fs::symlink_metadata(link) {
            Ok(m) if !m.file_type().is_symlink() => {
                return Err(LinkError::Occupied(link.to_path_buf()));
            }
            Ok(_) => std::fs::remove_file(link).map_err(io)?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(e)),
        }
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
        if rc != 0 {
            return Err(io(std::io::Error::last_os_error()));
        }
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
                .to_string_lossy()
                .into_owned(),
        );
        // The driver opens the slave by path; our own slave fd is closed so that closing the
        // master really hangs the line up.
        // SAFETY: we own both fds.
        drop(unsafe { OwnedFd::from_raw_fd(slave) });
        // SAFETY: `master` is an open descriptor that nothing else owns.
        let master = unsafe { File::from_raw_fd(master) };
        std::os::unix::fs::symlink(&slave_path, link).map_err(io)?;
        Ok(Pty { master, slave_path })
    }
}

impl Pty {
    /// Makes writes to the master return at once: with nobody reading the slave, what does
    /// not fit is dropped (as a serial port with no listener drops it) instead of blocking
    /// the writer — and with it the signal that should stop it.
    pub fn dropping_unread(&self) -> std::io::Result<()> {
        use std::os::fd::AsRawFd;
        let fd = self.master.as_raw_fd();
        // SAFETY: fcntl on a descriptor we own.
        let rc = unsafe {
            let flags = libc::fcntl(fd, libc::F_GETFL);
            libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK)
        };
        if rc < 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(())
    }
}

/// Removes `link` if it is still the symbolic link to `slave` (never a file that replaced it).
pub fn remove_link(link: &Path, slave: &Path) {
    if std::fs::read_link(link).is_ok_and(|t| t == slave) {
        let _ = std::fs::remove_file(link);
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
