//! Processor-in-the-loop: the flight software as firmware on an emulated
//! Cortex-M4F (QEMU `mps2-an386`), reached over its UART.
//!
//! [`QemuLink`] starts QEMU with the firmware ELF, connects to the emulated
//! serial port over loopback TCP, and carries the same encoded frames as the
//! in-process link ([`crate::sil::InProcess`]), byte for byte. A serial line
//! has no message boundaries, so the link knows how many frames answer a
//! request from the protocol itself: nothing for a configuration frame, a
//! command frame for each sensor frame, and after it an estimate frame when
//! one is due (every `estimate_every_steps` accepted sensor frames of a
//! configured primary; a refused sensor frame is answered by an idle
//! command and counts for nothing). QEMU is killed when the link is
//! dropped, on success, on error and on unwinding alike.

use crate::scenario::{FswFloat, Scenario};
use crate::sil::{self, FswLink, InProcess, RunOptions, SimError};
use protocol::{command_flags, DecodeError, Frame};
use std::io::{ErrorKind, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The QEMU system emulator for 32-bit Arm.
pub const QEMU_PROGRAM: &str = "qemu-system-arm";

/// Marker the firmware keeps in its image to name its float type.
const FLOAT_MARKER: &[u8] = b"comcal-fsw-float=";

/// Why the processor-in-the-loop link failed.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum QemuError {
    /// The firmware ELF is missing or unreadable.
    Firmware {
        /// The path given.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// QEMU could not be started (not installed, not on PATH?).
    Spawn {
        /// The program tried.
        program: String,
        /// Why.
        reason: String,
    },
    /// No free loopback port for the serial line.
    Port(String),
    /// QEMU exited.
    Exited {
        /// Its exit status.
        status: String,
        /// The end of what it wrote to stderr.
        stderr: String,
    },
    /// QEMU's serial port accepted no connection in time.
    ConnectTimeout {
        /// Time waited.
        waited: Duration,
    },
    /// The replies to a request did not complete in time.
    ReplyTimeout {
        /// Time waited.
        waited: Duration,
        /// Reply frames expected so far.
        expected_frames: usize,
        /// Reply frames complete.
        got_frames: usize,
        /// Bytes of a frame in progress.
        partial_bytes: usize,
    },
    /// The firmware closed the serial connection.
    Closed,
    /// Serial-line I/O failed.
    Io(String),
    /// A reply frame did not decode.
    Decode(DecodeError),
    /// A reply of the wrong kind (e.g. an estimate where a command was due).
    UnexpectedFrame(String),
    /// Bytes arrived that no request asked for.
    UnexpectedBytes(usize),
}

impl std::fmt::Display for QemuError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Firmware { path, reason } => {
                write!(f, "firmware ELF {}: {reason}", path.display())
            }
            Self::Spawn { program, reason } => write!(
                f,
                "cannot start {program}: {reason} (install it, e.g. apt-get install qemu-system-arm)"
            ),
            Self::Port(e) => write!(f, "no free loopback port: {e}"),
            Self::Exited { status, stderr } => write!(f, "QEMU exited ({status}): {stderr}"),
            Self::ConnectTimeout { waited } => {
                write!(f, "QEMU serial port not listening after {waited:?}")
            }
            Self::ReplyTimeout {
                waited,
                expected_frames,
                got_frames,
                partial_bytes,
            } => write!(
                f,
                "no complete reply from the firmware after {waited:?}: \
                 {got_frames} of {expected_frames} frames, {partial_bytes} bytes pending"
            ),
            Self::Closed => f.write_str("firmware closed the serial line"),
            Self::Io(e) => write!(f, "serial line: {e}"),
            Self::Decode(e) => write!(f, "reply from the firmware: {e}"),
            Self::UnexpectedFrame(k) => write!(f, "unexpected reply from the firmware: {k}"),
            Self::UnexpectedBytes(n) => {
                write!(f, "{n} bytes from the firmware that no request asked for")
            }
        }
    }
}

impl std::error::Error for QemuError {}

impl From<QemuError> for SimError {
    fn from(e: QemuError) -> Self {
        SimError::Link(e.to_string())
    }
}

/// How QEMU is run.
#[derive(Debug, Clone, PartialEq)]
pub struct QemuOptions {
    /// The emulator, [`QEMU_PROGRAM`] on PATH by default.
    pub program: PathBuf,
    /// Deterministic instruction counting (`-icount shift=0,align=off,sleep=off`):
    /// one virtual nanosecond per instruction, for the cost figures.
    pub icount: bool,
    /// Longest wait for the replies to one request.
    pub reply_timeout: Duration,
    /// Longest wait for QEMU's serial port to listen.
    pub connect_timeout: Duration,
}

impl Default for QemuOptions {
    fn default() -> Self {
        Self {
            program: PathBuf::from(QEMU_PROGRAM),
            icount: false,
            reply_timeout: Duration::from_secs(10),
            connect_timeout: Duration::from_secs(10),
        }
    }
}

/// Whether `program --version` runs.
pub fn qemu_available(program: &Path) -> bool {
    Command::new(program)
        .arg("--version")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The float type a comcal firmware ELF was built for, from the marker it
/// carries; `None` for an image without one.
pub fn firmware_float(elf: &Path) -> Result<Option<FswFloat>, QemuError> {
    let bytes = std::fs::read(elf).map_err(|e| QemuError::Firmware {
        path: elf.to_path_buf(),
        reason: e.to_string(),
    })?;
    let found = bytes
        .windows(FLOAT_MARKER.len() + 3)
        .find_map(|w| w.strip_prefix(FLOAT_MARKER));
    Ok(match found {
        Some(b"f32") => Some(FswFloat::F32),
        Some(b"f64") => Some(FswFloat::F64),
        _ => None,
    })
}

/// Collects what a child process writes to one of its pipes.
fn collect(mut from: impl Read + Send + 'static, into: Arc<Mutex<Vec<u8>>>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok(n) = from.read(&mut buf) {
            let Some(chunk) = buf.get(..n).filter(|c| !c.is_empty()) else {
                break;
            };
            into.lock()
                .unwrap_or_else(PoisonError::into_inner)
                .extend_from_slice(chunk);
        }
    })
}

fn free_port() -> Result<u16, QemuError> {
    let l =
        TcpListener::bind((Ipv4Addr::LOCALHOST, 0)).map_err(|e| QemuError::Port(e.to_string()))?;
    let port = l
        .local_addr()
        .map_err(|e| QemuError::Port(e.to_string()))?
        .port();
    Ok(port)
}

/// The flight software as firmware under QEMU, behind its UART.
#[derive(Debug)]
pub struct QemuLink {
    child: Child,
    stream: Option<TcpStream>,
    console: Arc<Mutex<Vec<u8>>>,
    stderr: Arc<Mutex<Vec<u8>>>,
    readers: Vec<JoinHandle<()>>,
    reply_timeout: Duration,
    /// Received bytes not yet part of a complete frame.
    rx: Vec<u8>,
}

impl QemuLink {
    /// Start QEMU with the firmware and connect to its serial port.
    pub fn start(elf: &Path) -> Result<Self, QemuError> {
        Self::start_with(elf, &QemuOptions::default())
    }

    /// [`QemuLink::start`] with options.
    pub fn start_with(elf: &Path, opts: &QemuOptions) -> Result<Self, QemuError> {
        if !elf.is_file() {
            return Err(QemuError::Firmware {
                path: elf.to_path_buf(),
                reason: "not a file".into(),
            });
        }
        // The port is free when picked but could be taken before QEMU binds
        // it: try again with another one then.
        let mut last = None;
        for _ in 0..3 {
            match Self::try_start(elf, opts) {
                Ok(link) => return Ok(link),
                Err(QemuError::Exited { status, stderr })
                    if stderr.contains("Address already in use") =>
                {
                    last = Some(QemuError::Exited { status, stderr });
                }
                Err(e) => return Err(e),
            }
        }
        Err(last.unwrap_or(QemuError::Port("no attempt made".into())))
    }

    fn try_start(elf: &Path, opts: &QemuOptions) -> Result<Self, QemuError> {
        let port = free_port()?;
        let mut cmd = Command::new(&opts.program);
        cmd.args(["-machine", "mps2-an386", "-cpu", "cortex-m4"])
            .args(["-display", "none", "-monitor", "none"])
            .args(["-semihosting-config", "enable=on,target=native"])
            .arg("-serial")
            .arg(format!("tcp:127.0.0.1:{port},server=on,wait=on,nodelay=on"));
        if opts.icount {
            cmd.args(["-icount", "shift=0,align=off,sleep=off"]);
        }
        cmd.arg("-kernel")
            .arg(elf)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let mut child = cmd.spawn().map_err(|e| QemuError::Spawn {
            program: opts.program.display().to_string(),
            reason: e.to_string(),
        })?;
        let console = Arc::new(Mutex::new(Vec::new()));
        let stderr = Arc::new(Mutex::new(Vec::new()));
        let mut readers = Vec::new();
        if let Some(out) = child.stdout.take() {
            readers.push(collect(out, Arc::clone(&console)));
        }
        if let Some(err) = child.stderr.take() {
            readers.push(collect(err, Arc::clone(&stderr)));
        }
        // From here on, Drop kills QEMU whatever happens.
        let mut link = Self {
            child,
            stream: None,
            console,
            stderr,
            readers,
            reply_timeout: opts.reply_timeout,
            rx: Vec::with_capacity(2 * protocol::MAX_ENCODED),
        };
        let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, port));
        let started = Instant::now();
        let stream = loop {
            match TcpStream::connect_timeout(&addr, Duration::from_millis(200)) {
                Ok(s) => break s,
                Err(_) => {
                    link.check_running()?;
                    if started.elapsed() > opts.connect_timeout {
                        return Err(QemuError::ConnectTimeout {
                            waited: started.elapsed(),
                        });
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        };
        stream
            .set_nodelay(true)
            .map_err(|e| QemuError::Io(e.to_string()))?;
        link.stream = Some(stream);
        Ok(link)
    }

    /// What the firmware wrote over semihosting so far (QEMU's stdout),
    /// e.g. the cost figures of a `cost` build, or defmt frames.
    pub fn console(&self) -> Vec<u8> {
        self.console
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    fn stderr_tail(&self) -> String {
        let e = self.stderr.lock().unwrap_or_else(PoisonError::into_inner);
        let tail = e.get(e.len().saturating_sub(2000)..).unwrap_or(&[]);
        String::from_utf8_lossy(tail).trim().to_string()
    }

    /// An error if QEMU has exited.
    fn check_running(&mut self) -> Result<(), QemuError> {
        match self.child.try_wait() {
            Ok(Some(status)) => {
                // Let the stderr reader catch up with the last words.
                std::thread::sleep(Duration::from_millis(50));
                Err(QemuError::Exited {
                    status: status.to_string(),
                    stderr: self.stderr_tail(),
                })
            }
            Ok(None) => Ok(()),
            Err(e) => Err(QemuError::Io(e.to_string())),
        }
    }

    fn stream(&mut self) -> Result<&mut TcpStream, QemuError> {
        self.stream.as_mut().ok_or(QemuError::Closed)
    }

    /// An error if bytes arrived that no request asked for (a reply the
    /// schedule did not foresee).
    fn check_idle(&mut self) -> Result<(), QemuError> {
        if !self.rx.is_empty() {
            return Err(QemuError::UnexpectedBytes(self.rx.len()));
        }
        let s = self.stream()?;
        let io = |e: std::io::Error| QemuError::Io(e.to_string());
        s.set_nonblocking(true).map_err(io)?;
        let mut probe = [0u8; 64];
        let peeked = s.peek(&mut probe);
        s.set_nonblocking(false).map_err(io)?;
        match peeked {
            Ok(0) => Err(QemuError::Closed),
            Ok(n) => Err(QemuError::UnexpectedBytes(n)),
            Err(e) if e.kind() == ErrorKind::WouldBlock => Ok(()),
            Err(e) => Err(io(e)),
        }
    }

    /// A serial-line error, or QEMU's exit when that is what caused it.
    fn io_error(&mut self, e: &std::io::Error) -> QemuError {
        // A reset line usually means QEMU is on its way out: give it a
        // moment to be reaped so the error says why.
        let waited = Instant::now();
        loop {
            if let Err(exited) = self.check_running() {
                return exited;
            }
            if waited.elapsed() > Duration::from_millis(500) {
                return QemuError::Io(e.to_string());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The timeout error with how far the replies got (expected, complete).
    fn timeout(&self, progress: (usize, usize)) -> QemuError {
        QemuError::ReplyTimeout {
            waited: self.reply_timeout,
            expected_frames: progress.0,
            got_frames: progress.1,
            partial_bytes: self.rx.len(),
        }
    }

    /// Read one complete reply frame, appending its bytes to `reply`.
    fn read_frame(
        &mut self,
        reply: &mut Vec<u8>,
        deadline: Instant,
        progress: (usize, usize),
    ) -> Result<Frame, QemuError> {
        loop {
            if let Some(end) = self.rx.iter().position(|&b| b == 0) {
                let frame: Vec<u8> = self.rx.drain(..=end).collect();
                reply.extend_from_slice(&frame);
                return protocol::decode(&frame).map_err(QemuError::Decode);
            }
            let Some(left) = deadline
                .checked_duration_since(Instant::now())
                .filter(|d| !d.is_zero())
            else {
                return Err(self.timeout(progress));
            };
            let mut buf = [0u8; 1024];
            let s = self.stream()?;
            s.set_read_timeout(Some(left))
                .map_err(|e| QemuError::Io(e.to_string()))?;
            match s.read(&mut buf) {
                Ok(0) => {
                    self.check_running()?;
                    return Err(QemuError::Closed);
                }
                Ok(n) => self.rx.extend_from_slice(buf.get(..n).unwrap_or(&[])),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    self.check_running()?;
                    return Err(self.timeout(progress));
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(self.io_error(&e)),
            }
        }
    }

    /// Send the encoded frames of `request`; append every reply byte to
    /// `reply`, returning once all the replies the protocol foresees are in.
    pub fn exchange_frames(
        &mut self,
        request: &[u8],
        reply: &mut Vec<u8>,
    ) -> Result<(), QemuError> {
        self.check_idle()?;
        // What each request frame asks for; frames the firmware refuses
        // without a reply (undecodable, wrong kind) ask for nothing.
        // Only a sensor frame is answered (a configuration frame is not);
        // whether an estimate follows its command the command says.
        let sensors = request
            .split(|&b| b == 0)
            .filter(|f| matches!(protocol::decode(f), Ok(Frame::Sensor(_))))
            .count();
        if let Err(e) = self.stream()?.write_all(request) {
            return Err(self.io_error(&e));
        }
        let deadline = Instant::now() + self.reply_timeout;
        let mut expected = 0usize;
        let mut got = 0usize;
        for _ in 0..sensors {
            expected += 1;
            let command = match self.read_frame(reply, deadline, (expected, got))? {
                Frame::Command(c) => c,
                other => {
                    return Err(QemuError::UnexpectedFrame(format!(
                        "{:?} frame where a command was due",
                        other.kind()
                    )))
                }
            };
            got += 1;
            if command.flags & command_flags::ESTIMATE_FOLLOWS != 0 {
                expected += 1;
                match self.read_frame(reply, deadline, (expected, got))? {
                    Frame::Estimate(_) => got += 1,
                    other => {
                        return Err(QemuError::UnexpectedFrame(format!(
                            "{:?} frame where an estimate was due",
                            other.kind()
                        )))
                    }
                }
            }
        }
        if !self.rx.is_empty() {
            return Err(QemuError::UnexpectedBytes(self.rx.len()));
        }
        Ok(())
    }

    /// Close the serial line and stop QEMU; returns what the firmware wrote
    /// over semihosting. Dropping the link does the same, silently.
    pub fn stop(mut self) -> Vec<u8> {
        self.shutdown();
        self.console()
    }

    fn shutdown(&mut self) {
        self.stream = None;
        // The firmware never exits on its own: kill, then reap.
        let _ = self.child.kill();
        let _ = self.child.wait();
        for r in self.readers.drain(..) {
            let _ = r.join();
        }
    }
}

impl Drop for QemuLink {
    fn drop(&mut self) {
        self.shutdown();
    }
}

impl FswLink for QemuLink {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        self.exchange_frames(request, reply).map_err(SimError::from)
    }
}

/// Either kind of link, so that one run can mix them (e.g. the primary on
/// QEMU, the secondary in process) in `sil::run_with`'s `[L; 2]`.
#[derive(Debug)]
pub enum AnyLink {
    /// In this process.
    InProcess(InProcess),
    /// Firmware under QEMU.
    Qemu(Box<QemuLink>),
}

impl FswLink for AnyLink {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        match self {
            Self::InProcess(l) => l.exchange(request, reply),
            Self::Qemu(l) => l.exchange(request, reply),
        }
    }
}

/// What a firmware built with the `cost` feature measured on itself under
/// `-icount` (instructions, not cycles: QEMU models no pipeline).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CostFigures {
    /// Control steps (sensor frames answered) measured.
    pub steps: u64,
    /// Instructions per control step (decode, onboard loop, encode), mean.
    pub instructions_mean: u64,
    /// The same, largest.
    pub instructions_max: u64,
    /// The same, smallest.
    pub instructions_min: u64,
    /// Stack high-water mark by painting, bytes.
    pub stack_bytes: u64,
    /// The stack used the whole painted window: `stack_bytes` is a lower bound.
    pub stack_clipped: bool,
}

/// The last report line of a `cost` build's semihosting output.
pub fn parse_cost(console: &str) -> Option<CostFigures> {
    let line = console
        .lines()
        .rev()
        .find(|l| l.starts_with("cost: steps "))?;
    let words: Vec<&str> = line.split_whitespace().collect();
    let after = |key: &str| -> Option<&str> {
        let i = words.iter().position(|w| *w == key)?;
        words.get(i + 1).copied()
    };
    let num = |key: &str| after(key).and_then(|w| w.parse::<u64>().ok());
    let stack = after("high-water")?;
    let clipped = stack.starts_with(">=");
    Some(CostFigures {
        steps: num("steps")?,
        instructions_mean: num("mean")?,
        instructions_max: num("max")?,
        instructions_min: num("min")?,
        stack_bytes: stack.trim_start_matches(">=").parse().ok()?,
        stack_clipped: clipped,
    })
}

/// Run `scenario` with the primary on a `cost` firmware build under
/// `-icount` (the secondary in process) and return what the firmware
/// measured. The firmware reports every 100 control steps, so the figures
/// cover the run up to its last full hundred.
pub fn measure_cost(elf: &Path, scenario: &Scenario) -> Result<CostFigures, SimError> {
    let float = firmware_float(elf)?;
    if float != Some(scenario.onboard.float) {
        return Err(QemuError::Firmware {
            path: elf.to_path_buf(),
            reason: format!(
                "built for {}, the scenario runs {}",
                float.map_or("an unknown float type".to_string(), |f| f.to_string()),
                scenario.onboard.float
            ),
        }
        .into());
    }
    let opts = QemuOptions {
        icount: true,
        ..QemuOptions::default()
    };
    let link = QemuLink::start_with(elf, &opts)?;
    let mut links = [
        AnyLink::Qemu(Box::new(link)),
        AnyLink::InProcess(InProcess::new(scenario.onboard.float)),
    ];
    let run = sil::run_with(scenario, &RunOptions::default(), &mut links)?;
    let steps = run.summary.frames_sent.saturating_sub(1);
    let expected = steps - steps % 100;
    let [AnyLink::Qemu(link), _] = links else {
        return Err(SimError::Link("no QEMU link".into()));
    };
    // The report is written before the reply that closes its step; give the
    // console reader a moment to pass it on.
    let waited = Instant::now();
    loop {
        let text = String::from_utf8_lossy(&link.console()).into_owned();
        match parse_cost(&text) {
            Some(c) if c.steps >= expected => return Ok(c),
            _ if waited.elapsed() > Duration::from_secs(5) => {
                return Err(SimError::Link(format!(
                    "no cost report for {expected} steps from the firmware (is it a `cost` build?); it wrote: {}",
                    text.trim()
                )))
            }
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}
