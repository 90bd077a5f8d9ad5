//! The QEMU process: started with the firmware, its serial port reached
//! over loopback TCP, its stdout (the firmware's semihosting console) and
//! stderr collected, killed when the link is dropped.

use super::error::QemuError;
use super::options::QemuOptions;
use std::io::Read;
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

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
    let l = TcpListener::bind((Ipv4Addr::LOCALHOST, 0)).map_err(QemuError::Port)?;
    let port = l.local_addr().map_err(QemuError::Port)?.port();
    Ok(port)
}

/// The flight software as firmware under QEMU, behind its UART.
#[derive(Debug)]
pub struct QemuLink {
    pub(super) child: Child,
    pub(super) stream: Option<TcpStream>,
    pub(super) console: Arc<Mutex<Vec<u8>>>,
    pub(super) stderr: Arc<Mutex<Vec<u8>>>,
    pub(super) readers: Vec<JoinHandle<()>>,
    pub(super) reply_timeout: Duration,
    /// Received bytes not yet part of a complete frame.
    pub(super) rx: Vec<u8>,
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
        Err(last.unwrap_or(QemuError::Port(std::io::Error::other("no attempt made"))))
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
        cmd.args(&opts.extra_args);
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
        stream.set_nodelay(true).map_err(QemuError::Io)?;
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

    pub(super) fn stderr_tail(&self) -> String {
        let e = self.stderr.lock().unwrap_or_else(PoisonError::into_inner);
        let tail = e.get(e.len().saturating_sub(2000)..).unwrap_or(&[]);
        String::from_utf8_lossy(tail).trim().to_string()
    }

    /// An error if QEMU has exited.
    pub(super) fn check_running(&mut self) -> Result<(), QemuError> {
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
            Err(e) => Err(QemuError::Io(e)),
        }
    }

    pub(super) fn stream(&mut self) -> Result<&mut TcpStream, QemuError> {
        self.stream.as_mut().ok_or(QemuError::Closed)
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
