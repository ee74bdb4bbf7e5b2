//! The firmware's only contact with the outside: read the recording, write a line, exit. Behind a
//! trait so a board crate can replace semihosting (which needs a debugger on real hardware) with a
//! UART and flash-resident recording.

use cortex_m_semihosting::{debug, hio, nr};

/// What the I/O layer can fail at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IoError {
    /// The host gave no recording path (`-append PATH` on the QEMU command line).
    NoRecordingPath,
    /// The recording path does not fit the path buffer.
    PathTooLong,
    /// The host could not open the recording.
    Open,
    /// The recording ended before the requested bytes.
    ShortRead,
    /// Reading from the host failed.
    Read,
    /// Writing to the host failed.
    Write,
}

impl core::fmt::Display for IoError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            IoError::NoRecordingPath => {
                "no recording path: run QEMU with `-append PATH` (cargo run ... -- -append PATH)"
            }
            IoError::PathTooLong => "recording path too long",
            IoError::Open => "cannot open the recording",
            IoError::ShortRead => "the recording is truncated",
            IoError::Read => "reading the recording failed",
            IoError::Write => "writing to the host failed",
        })
    }
}

/// Input, output and exit of the firmware.
pub trait Io {
    /// Fills `buf` with the next bytes of the recording.
    fn read_exact(&mut self, buf: &mut [u8]) -> Result<(), IoError>;
    /// Writes `line` and a newline.
    fn write_line(&mut self, line: &str) -> Result<(), IoError>;
    /// Length of the recording in bytes, if the transport knows it.
    fn input_len(&mut self) -> Option<usize>;
    /// Ends the program with success or failure.
    fn exit(&mut self, success: bool) -> !;
}

/// Capacity of the command-line and path buffers.
const PATH_CAP: usize = 256;

/// ARM semihosting (QEMU `-semihosting-config enable=on,target=native`): the recording is the file
/// named by the second word of the semihosting command line (QEMU: `-kernel ELF -append PATH`),
/// output goes to the host's stdout, exit through `SYS_EXIT` (QEMU's exit status 0 or 1).
pub struct Semihosting {
    fd: usize,
    stdout: Option<hio::HostStream>,
}

/// Calls semihosting operation `op` with the argument block `args`.
///
/// # Safety
/// `args` must be the argument block `op` expects; every pointer in it must be valid for the
/// host's reads and writes of the lengths given next to it, for the duration of the call.
unsafe fn semihost(op: usize, args: &mut [usize]) -> usize {
    // SAFETY: the caller guarantees the block; the host may write through the pointers in it and
    // into the block itself, which `syscall1` allows (its asm does not claim `nomem`).
    unsafe { cortex_m_semihosting::syscall1(op, args.as_mut_ptr() as usize) }
}

impl Semihosting {
    /// Opens the recording named on the command line and the host's stdout. Out of line: its
    /// path buffers are off the stack afterwards.
    #[inline(never)]
    pub fn open() -> Result<Self, IoError> {
        let stdout = hio::hstdout().ok();
        let mut cmdline = [0u8; PATH_CAP];
        let mut block = [cmdline.as_mut_ptr() as usize, cmdline.len()];
        // SAFETY: SYS_GET_CMDLINE takes [buffer, length]; the buffer is `cmdline`, valid for
        // `cmdline.len()` bytes; the host writes the NUL-terminated line and its length.
        let rc = unsafe { semihost(nr::GET_CMDLINE, &mut block) };
        if rc != 0 {
            return Err(IoError::NoRecordingPath);
        }
        let len = block[1].min(cmdline.len());
        let line = cmdline.get(..len).unwrap_or(&[]);
        // argv[0] is the kernel, argv[1] the recording.
        let path = line
            .split(|b| *b == b' ')
            .filter(|w| !w.is_empty())
            .nth(1)
            .ok_or(IoError::NoRecordingPath)?;
        let mut name = [0u8; PATH_CAP];
        name.get_mut(..path.len())
            .filter(|_| path.len() < PATH_CAP)
            .ok_or(IoError::PathTooLong)?
            .copy_from_slice(path);
        let mut block = [name.as_ptr() as usize, nr::open::R_BINARY, path.len()];
        // SAFETY: SYS_OPEN takes [NUL-terminated name, mode, length without the NUL]; `name`
        // holds `path` followed by at least one zero byte.
        let fd = unsafe { semihost(nr::OPEN, &mut block) };
        if fd as isize == -1 {
            return Err(IoError::Open);
        }
        Ok(Self { fd, stdout })
    }
}

impl Io for Semihosting {
    fn read_exact(&mut self, mut buf: &mut [u8]) -> Result<(), IoError> {
        while !buf.is_empty() {
            let mut block = [self.fd, buf.as_mut_ptr() as usize, buf.len()];
            // SAFETY: SYS_READ takes [handle, buffer, length]; `buf` is valid for writes of
            // `buf.len()` bytes. It returns the number of bytes NOT read.
            let left = unsafe { semihost(nr::READ, &mut block) };
            if left == buf.len() {
                return Err(IoError::ShortRead);
            }
            if left > buf.len() {
                return Err(IoError::Read);
            }
            let done = buf.len() - left;
            buf = buf.get_mut(done..).ok_or(IoError::Read)?;
        }
        Ok(())
    }

    fn write_line(&mut self, line: &str) -> Result<(), IoError> {
        let out = self.stdout.as_mut().ok_or(IoError::Write)?;
        out.write_all(line.as_bytes()).map_err(|_| IoError::Write)?;
        out.write_all(b"\n").map_err(|_| IoError::Write)
    }

    fn input_len(&mut self) -> Option<usize> {
        let mut block = [self.fd];
        // SAFETY: SYS_FLEN takes [handle] and returns the file length or -1.
        let n = unsafe { semihost(nr::FLEN, &mut block) };
        (n as isize >= 0).then_some(n)
    }

    fn exit(&mut self, success: bool) -> ! {
        debug::exit(if success {
            debug::EXIT_SUCCESS
        } else {
            debug::EXIT_FAILURE
        });
        loop {
            cortex_m::asm::wfi();
        }
    }
}
