//! The Rerun web viewer for a room of browsers: the Wasm viewer the `rerun` crate ships, hosted
//! over HTTP, and the SDK's gRPC server the page connects to, fed from `.rrd` files (their own
//! store ids and blueprint, message for message) or by a running replay streaming into it.

use crate::sdk;
use std::io::BufReader;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener};
use std::path::{Path, PathBuf};

use crate::sdk::grpc_server::GrpcServerSink;
use crate::sdk::sink::LogSink;
use crate::sdk::web_viewer::WebViewerConfig;
use crate::sdk::{MemoryLimit, PlaybackBehavior, ServerOptions};
use re_log_encoding::DecoderApp;

use crate::error::{Error, Result};
use crate::sdk::VideoStream;
use crate::sdk::components::VideoCodec;
use crate::sdk::log::{Chunk, LogMsg};
use crate::video::Viewer;

/// The most recording data a browser's viewer is given: the viewer is 32-bit Wasm (4 GiB of
/// address space at most, shared with its own caches, decoded images and the GPU's staging
/// buffers), so half of it.
pub const WEB_VIEWER_MAX_BYTES: u64 = 2 << 30;

/// Where and how the viewer is served.
#[derive(Debug, Clone, PartialEq)]
pub struct ServeOptions {
    /// The address both servers listen on (loopback unless asked otherwise).
    pub bind_ip: IpAddr,
    /// The HTTP port of the page and the Wasm.
    pub web_port: u16,
    /// The gRPC port the page fetches the data from.
    pub grpc_port: u16,
    /// What the gRPC server keeps for viewers that connect later; recordings larger are refused
    /// (the server would drop their oldest data).
    pub memory_limit_bytes: u64,
}

impl Default for ServeOptions {
    fn default() -> Self {
        ServeOptions {
            bind_ip: IpAddr::V4(Ipv4Addr::LOCALHOST),
            web_port: 9090,
            grpc_port: 9876,
            memory_limit_bytes: WEB_VIEWER_MAX_BYTES,
        }
    }
}

impl ServeOptions {
    pub fn with_bind_ip(mut self, bind_ip: IpAddr) -> Self {
        self.bind_ip = bind_ip;
        self
    }
    pub fn with_web_port(mut self, port: u16) -> Self {
        self.web_port = port;
        self
    }
    pub fn with_grpc_port(mut self, port: u16) -> Self {
        self.grpc_port = port;
        self
    }
    pub fn with_memory_limit_bytes(mut self, bytes: u64) -> Self {
        self.memory_limit_bytes = bytes;
        self
    }

    /// Refuses, before anything is served, recordings of `bytes` (on disk, or estimated for a
    /// replay) that a browser's viewer or the server's memory limit cannot hold.
    pub fn check_size(&self, bytes: u64, what: &str) -> Result<()> {
        let gib = |b: u64| b as f64 / f64::from(1u32 << 30);
        if bytes > WEB_VIEWER_MAX_BYTES {
            return Err(Error::invalid(format!(
                "{what}: {:.2} GiB is too large for the web viewer (32-bit Wasm holds about \
                 {:.0} GiB of recording): make smaller recordings with `replay --split clip` (or \
                 --split MINUTES) and serve one at a time, or log fewer frames with --log-every N \
                 (and --log-scale)",
                gib(bytes),
                gib(WEB_VIEWER_MAX_BYTES)
            )));
        }
        if bytes > self.memory_limit_bytes {
            return Err(Error::invalid(format!(
                "{what}: {:.2} GiB is more than --memory-limit ({:.2} GiB): the server would drop \
                 the oldest data; raise --memory-limit",
                gib(bytes),
                gib(self.memory_limit_bytes)
            )));
        }
        Ok(())
    }
}

/// Parses `--memory-limit` as the SDK does (`2GB`, `500MiB`, `25%` of the machine's memory).
pub fn parse_memory_limit(s: &str) -> std::result::Result<u64, String> {
    // (`unlimited`: u64::MAX)
    match MemoryLimit::parse(s)?.as_bytes() {
        0 => Err(format!("a memory limit must be above 0, got {s:?}")),
        bytes => Ok(bytes),
    }
}

/// A hosted web viewer: the page and the Wasm over HTTP, and the gRPC server with the data.
/// Both stop when it is dropped (the HTTP server with the process).
pub struct WebViewer {
    grpc: GrpcServerSink,
    grpc_url: String,
    viewer_url: String,
    listening: String,
}

impl WebViewer {
    /// Starts both servers (a port in use is an error naming it).
    pub fn start(options: &ServeOptions) -> Result<WebViewer> {
        // The gRPC server binds in its own thread and only logs a failure there: try the port
        // first so that a port in use is an error here.
        port_free(
            SocketAddr::new(options.bind_ip, options.grpc_port),
            "--grpc-port",
        )?;
        // The address a browser on this machine reaches (all interfaces: loopback).
        let host = if options.bind_ip.is_unspecified() {
            IpAddr::V4(Ipv4Addr::LOCALHOST)
        } else {
            options.bind_ip
        };
        let page = host_page(options)?;
        let web_port = page.rsplit(':').next().unwrap_or_default();
        let server_options = ServerOptions {
            playback_behavior: PlaybackBehavior::OldestFirst,
            memory_limit: MemoryLimit::from_bytes(options.memory_limit_bytes),
            // The gRPC server takes requests from localhost pages only, unless told otherwise:
            // open to others, the page comes from this machine's address on the web port.
            cors_allowed_origins: if options.bind_ip.is_loopback() {
                Vec::new()
            } else {
                vec![format!("http://*:{web_port}")]
            },
        };
        let grpc = GrpcServerSink::new(
            &options.bind_ip.to_string(),
            options.grpc_port,
            server_options,
        )
        .map_err(|e| Error::invalid(format!("--bind {}: {e}", options.bind_ip)))?;
        let grpc_url = format!(
            "rerun+http://{}/proxy",
            SocketAddr::new(host, options.grpc_port)
        );
        let viewer_url = page_url(&page, &grpc_url);
        let listening = format!(
            "{} (the page and its Wasm at {page}, the data over gRPC on port {})",
            options.bind_ip, options.grpc_port
        );
        Ok(WebViewer {
            grpc,
            grpc_url,
            viewer_url,
            listening,
        })
    }

    /// The page, pointed at the gRPC server (what to open in a browser).
    pub fn viewer_url(&self) -> &str {
        &self.viewer_url
    }

    /// The gRPC server's proxy URL (what a replay streams into).
    pub fn grpc_url(&self) -> &str {
        &self.grpc_url
    }

    /// Where the servers listen, for the user.
    pub fn listening(&self) -> &str {
        &self.listening
    }

    /// Forwards every message of an `.rrd` file to the server (its recording, blueprint and
    /// store ids as written): how many, and the video streams among them the web viewer cannot
    /// play.
    pub fn forward_rrd(&self, path: &Path) -> Result<Forwarded> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let bad = |e: &dyn std::fmt::Display| Error::BadRrd(format!("{}: {e}", path.display()));
        let mut messages = 0u64;
        let mut unplayable = Vec::new();
        for msg in DecoderApp::decode_lazy(BufReader::new(file)) {
            let msg = msg.map_err(|e| bad(&e))?;
            if let LogMsg::ArrowMsg(store, arrow) = &msg
                && store.is_recording()
            {
                let chunk = Chunk::from_arrow_msg(arrow).map_err(|e| bad(&e))?;
                for codec in chunk
                    .iter_component::<VideoCodec>(VideoStream::descriptor_codec().component)
                    .flat_map(|codecs| codecs.to_vec())
                {
                    let stream = (chunk.entity_path().to_string(), codec);
                    if !Viewer::Web.plays_codec(codec) && !unplayable.contains(&stream) {
                        unplayable.push(stream);
                    }
                }
            }
            self.grpc.send(msg);
            messages += 1;
        }
        if messages == 0 {
            return Err(Error::BadRrd(format!(
                "{}: holds no Rerun message",
                path.display()
            )));
        }
        self.grpc
            .flush_blocking(std::time::Duration::from_secs(60))
            .map_err(|e| Error::Rerun(format!("{}: {e}", path.display())))?;
        Ok(Forwarded {
            messages,
            unplayable,
        })
    }
}

/// What [`WebViewer::forward_rrd`] sent of a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Forwarded {
    pub messages: u64,
    /// The `VideoStream`s (entity, codec) the web viewer cannot play (H.265: browsers on Linux
    /// have no H.265 decoder), each once: their views stay empty in such a browser.
    pub unplayable: Vec<(String, VideoCodec)>,
}

impl Forwarded {
    /// One warning line per unplayable stream of `path`, saying what to do instead.
    pub fn warnings(&self, path: &Path) -> Vec<String> {
        self.unplayable
            .iter()
            .map(|(entity, codec)| {
                format!(
                    "warning: {}: {entity} is {codec} video, which the web viewer plays only in \
                     browsers with an {codec} decoder (not Chromium or Firefox on Linux): there \
                     the view stays empty; replay the recording with --serve-web, or with \
                     --video h264 -o OUT.rrd, for H.264 the browsers play",
                    path.display()
                )
            })
            .collect()
    }
}

/// Fails, naming `option` and the address, unless this machine can listen on `addr` now (a
/// server that binds in a thread of its own, or in another process, only logs its failure).
pub(crate) fn port_free(addr: SocketAddr, option: &str) -> Result<()> {
    TcpListener::bind(addr).map(drop).map_err(|e| {
        Error::Listen(format!(
            "{option} {}: cannot listen on {addr}: {e}",
            addr.port()
        ))
    })
}

/// Hosts the viewer's page and Wasm over HTTP (until the process ends) on `options`' address and
/// web port; the page's base URL (`http://127.0.0.1:PORT` for all interfaces, with the port the
/// system picked for port 0).
pub fn host_page(options: &ServeOptions) -> Result<String> {
    let web = sdk::serve_web_viewer(WebViewerConfig {
        bind_ip: options.bind_ip.to_string(),
        web_port: options.web_port.into(),
        connect_to: Vec::new(),
        open_browser: false,
        ..Default::default()
    })
    .map_err(|e| Error::Listen(format!("--port {}: {e}", options.web_port)))?;
    let page = web.server_url();
    web.detach();
    Ok(page)
}

/// The page pointed at `url` (a gRPC proxy or a catalog server).
pub fn page_url(page: &str, url: &str) -> String {
    format!(
        "{page}/?url={}",
        percent_encoding::utf8_percent_encode(url, percent_encoding::NON_ALPHANUMERIC)
    )
}

/// The size of files on disk, refused when one is missing, a folder or empty.
pub fn file_bytes(paths: &[PathBuf]) -> Result<u64> {
    let mut total = 0u64;
    for path in paths {
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if !meta.is_file() || meta.len() == 0 {
            return Err(Error::invalid(format!(
                "{}: an empty file or a folder, not a recording",
                path.display()
            )));
        }
        total = total.saturating_add(meta.len());
    }
    Ok(total)
}

/// Refuses, before anything is served, a file that does not start as a Rerun recording.
pub fn check_rrd(path: &Path) -> Result<()> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let not_rrd = |why: String| {
        Error::invalid(format!(
            "{}: not a Rerun recording (.rrd): {why}",
            path.display()
        ))
    };
    match DecoderApp::decode_lazy(BufReader::new(file)).next() {
        Some(Ok(_)) => Ok(()),
        Some(Err(e)) => Err(not_rrd(e.to_string())),
        None => Err(not_rrd("it holds no message".into())),
    }
}
