//! The results folder as a Rerun catalog: Rerun's own data server (`rerun server -d`, the
//! program of the pinned rerun-sdk, not linked in: its `oss_server` brings lance into every
//! build) over a folder of `.rrd` files, bound like `serve` (docs/design.md#rerun-layout).

use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpStream};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::error::{Error, Result};
use crate::serve::port_free;

/// The rerun-sdk whose `rerun` program serves the catalog: the SDK version this crate links.
pub const RERUN_VERSION: &str = "0.36.3";

/// The server's last log lines an error quotes.
const LOG_LINES_KEPT: usize = 20;

/// How long the server may take to load the folder and listen.
const START_TIMEOUT: Duration = Duration::from_secs(300);

/// A running `rerun server` over one folder; stopped when dropped.
pub struct CatalogServer {
    child: Child,
    addr: SocketAddr,
    url: String,
}

/// The `rerun` program: `$RERUN`, else `rerun` on the PATH.
fn rerun_program() -> PathBuf {
    std::env::var_os("RERUN").map_or_else(|| PathBuf::from("rerun"), PathBuf::from)
}

fn missing(why: String) -> Error {
    Error::Program(format!(
        "serve --catalog runs Rerun's data server, `rerun server` of rerun-sdk {RERUN_VERSION}: \
         {why}; install it with `pip install rerun-sdk=={RERUN_VERSION}` (or set RERUN to its \
         `rerun` program)"
    ))
}

/// The `.rrd` files of a results folder, in name order (what the server serves as segments).
pub fn rrd_files(folder: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(folder).map_err(|e| {
        Error::invalid(format!(
            "--catalog {}: not a folder ({e})",
            folder.display()
        ))
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| Some(e.ok()?.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "rrd"))
        .collect();
    files.sort();
    Ok(files)
}

impl CatalogServer {
    /// Starts the server on `bind_ip:port` with `folder`'s recordings as the dataset `dataset`,
    /// and waits until it listens (a busy port, a missing or other `rerun` is an error here).
    /// `page_origin`: the origin of a page on another machine's browser allowed to query it
    /// (the server allows only localhost pages on its own).
    pub fn start(
        folder: &Path,
        dataset: &str,
        bind_ip: IpAddr,
        port: u16,
        page_origin: Option<&str>,
    ) -> Result<CatalogServer> {
        if folder.as_os_str().is_empty() {
            return Err(Error::invalid("--catalog is empty: name a results folder"));
        }
        if rrd_files(folder)?.is_empty() {
            return Err(Error::invalid(format!(
                "--catalog {}: holds no .rrd recording (`replay -o` writes them)",
                folder.display()
            )));
        }
        let program = rerun_program();
        let version = Command::new(&program)
            .arg("--version")
            .output()
            .map_err(|e| missing(format!("{} cannot run ({e})", program.display())))?;
        let version = String::from_utf8_lossy(&version.stdout).into_owned();
        if !version.split_whitespace().any(|w| w == RERUN_VERSION) {
            return Err(missing(format!(
                "{} is {:?}",
                program.display(),
                version.lines().next().unwrap_or_default()
            )));
        }
        port_free(SocketAddr::new(bind_ip, port), "--grpc-port")?;
        let mut command = Command::new(&program);
        command
            .arg("server")
            // its own default host is 0.0.0.0: always say where
            .args(["--host", &bind_ip.to_string(), "--port", &port.to_string()]);
        if let Some(origin) = page_origin {
            command.args(["--cors-allow-origin", origin]);
        }
        let mut child = command
            .arg("--dataset")
            .arg(format!("{dataset}={}", folder.display()))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            // its own process group: pip's `rerun` is a Python wrapper that runs the server as
            // its child, and both must stop with us
            .process_group(0)
            .spawn()
            .map_err(|e| missing(format!("{} cannot run ({e})", program.display())))?;
        // Its log, drained (a full pipe would stop it), its last lines kept for an error.
        let log = Arc::new(Mutex::new(VecDeque::new()));
        if let Some(stderr) = child.stderr.take() {
            let log = Arc::clone(&log);
            std::thread::spawn(move || {
                for line in BufReader::new(stderr).lines().map_while(|l| l.ok()) {
                    if let Ok(mut l) = log.lock() {
                        if l.len() == LOG_LINES_KEPT {
                            l.pop_front();
                        }
                        l.push_back(line);
                    }
                }
            });
        }
        let host = if bind_ip.is_unspecified() {
            IpAddr::V4(Ipv4Addr::LOCALHOST)
        } else {
            bind_ip
        };
        let reach = SocketAddr::new(host, port);
        let started = Instant::now();
        loop {
            if let Some(status) = child
                .try_wait()
                .map_err(|e| Error::Program(e.to_string()))?
            {
                std::thread::sleep(Duration::from_millis(100));
                let err = log
                    .lock()
                    .map(|l| Vec::from(l.clone()).join("\n"))
                    .unwrap_or_default();
                return Err(Error::Program(format!(
                    "rerun server over {} stopped ({status}): {}",
                    folder.display(),
                    err.trim()
                )));
            }
            if TcpStream::connect_timeout(&reach, Duration::from_millis(200)).is_ok() {
                break;
            }
            if started.elapsed() > START_TIMEOUT {
                stop_group(&mut child);
                return Err(Error::Program(format!(
                    "rerun server over {} did not listen on {reach} within {} s",
                    folder.display(),
                    START_TIMEOUT.as_secs()
                )));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        Ok(CatalogServer {
            child,
            addr: reach,
            url: format!("rerun+http://{reach}"),
        })
    }

    /// The catalog's address (`rerun+http://HOST:PORT`), for the viewer and `CatalogClient`.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Where this machine reaches the server.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The server's process id (its memory is the user's to watch).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }
}

/// Stops the server's whole process group (the wrapper and the server it runs): asked first
/// (SIGTERM), killed after 5 s.
fn stop_group(child: &mut Child) {
    let Ok(pgid) = libc::pid_t::try_from(child.id()) else {
        return;
    };
    // SAFETY: kill(2) on our own child's process group; no memory is touched.
    unsafe { libc::kill(-pgid, libc::SIGTERM) };
    let asked = Instant::now();
    while asked.elapsed() < Duration::from_secs(5) {
        if matches!(child.try_wait(), Ok(Some(_))) {
            // the wrapper is gone; its server may still be stopping
            std::thread::sleep(Duration::from_millis(200));
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    // SAFETY: as above.
    unsafe { libc::kill(-pgid, libc::SIGKILL) };
    let _ = child.wait();
}

impl Drop for CatalogServer {
    fn drop(&mut self) {
        stop_group(&mut self.child);
    }
}
