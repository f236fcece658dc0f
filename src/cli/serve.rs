//! `esd-replay serve` and the options `replay --serve-web` shares with it: the Rerun web viewer
//! with `.rrd` recordings, for a room of trainees with browsers, or (`--catalog DIR`) over a
//! results folder served as a Rerun catalog.

use std::net::IpAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use super::UsageError;
use esd_report::{Export, OutputOptions};
use esd_rerun::catalog::{CatalogServer, rrd_files};
use esd_rerun::links::{self, CatalogWorst, EntryId};
use esd_rerun::serve::{
    ServeOptions, WebViewer, check_rrd, file_bytes, host_page, page_url, parse_memory_limit,
};

/// Where the web viewer listens.
#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {
    /// The HTTP port of the viewer's page and Wasm.
    #[arg(long, value_name = "PORT", default_value_t = 9090)]
    pub port: u16,
    /// The port of the gRPC server the page loads the recordings from.
    #[arg(long, value_name = "PORT", default_value_t = 9876, value_parser = clap::value_parser!(u16).range(1..))]
    pub grpc_port: u16,
    /// The address to listen on: 127.0.0.1 (this machine only) unless told otherwise, e.g.
    /// 0.0.0.0 for every machine on the network.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// What the server keeps for viewers (e.g. 2GB, 500MiB, 25%); larger recordings are refused.
    #[arg(long, value_name = "SIZE", default_value = "2GiB", value_parser = parse_memory_limit)]
    pub memory_limit: u64,
}

impl ServeArgs {
    pub fn options(&self) -> ServeOptions {
        ServeOptions::default()
            .with_bind_ip(self.bind)
            .with_web_port(self.port)
            .with_grpc_port(self.grpc_port)
            .with_memory_limit_bytes(self.memory_limit)
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// The Rerun recordings to show (written by `replay`), each with its blueprint.
    #[arg(required_unless_present = "catalog", value_name = "OUT.rrd")]
    recordings: Vec<PathBuf>,
    /// Serve a results folder's `.rrd` files (`replay` outputs, what `esd-replay-ray --command
    /// replay` leaves) as a Rerun catalog: Rerun's data server (`rerun server` of the pinned
    /// rerun-sdk, on --grpc-port) and the web viewer pointed at it, whose Segments table lists
    /// the procedures with their properties (mean MAE, models, worst frames...).
    #[arg(long, value_name = "DIR", conflicts_with = "recordings")]
    catalog: Option<PathBuf>,
    /// With --catalog: how many recordings' worst frames to list per metric, each with a link
    /// that opens the recording at the frame.
    #[arg(long, value_name = "N", default_value_t = 5, requires = "catalog")]
    worst: usize,
    /// With --catalog: the worst frames and their links as JSON, CSV and markdown (the links
    /// hold the dataset's id of this start of the server: they last as long as it runs).
    #[command(flatten)]
    output: super::output_args::OutputArgs,
    #[command(flatten)]
    serve: ServeArgs,
}

/// Says where the viewer is (stdout: the URL, one line, for scripts) and how far it reaches.
pub fn announce(viewer: &WebViewer, options: &ServeOptions) {
    if options.bind_ip.is_loopback() {
        eprintln!(
            "serving on {} only: this machine's browsers (--bind 0.0.0.0 for the network)",
            viewer.listening()
        );
    } else if options.bind_ip.is_unspecified() {
        eprintln!(
            "serving on {}: every machine that reaches this one; from another machine, put this \
             machine's address in place of 127.0.0.1 (both places in the URL)",
            viewer.listening()
        );
    } else {
        eprintln!("serving on {}", viewer.listening());
    }
    println!("{}", viewer.viewer_url());
}

/// Blocks until Ctrl-C (`stop` set), keeping the servers up.
pub fn wait_for_stop(stop: &AtomicBool) {
    eprintln!("serving until Ctrl-C");
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
}

/// The catalog: the data server over the folder, the page pointed at it, and the links to the
/// worst frames across its recordings.
fn catalog(
    folder: &std::path::Path,
    options: &ServeOptions,
    worst: usize,
    output: &OutputOptions,
) -> anyhow::Result<ExitCode> {
    let dataset = folder
        .canonicalize()
        .ok()
        .and_then(|p| {
            p.file_name()
                .map(|n| esd_core::file_name::slug(&n.to_string_lossy()))
        })
        .unwrap_or_else(|| "results".into());
    let page = host_page(options)?;
    // A page opened from another machine comes from this one's address on the web port.
    let page_origin = (!options.bind_ip.is_loopback()).then(|| {
        let web_port = page.rsplit(':').next().unwrap_or_default();
        format!("http://*:{web_port}")
    });
    let server = CatalogServer::start(
        folder,
        &dataset,
        options.bind_ip,
        options.grpc_port,
        page_origin.as_deref(),
    )?;
    // the dataset's id, new at every start of the server: the page opens its Segments table
    let entry = links::dataset_entry_id(server.addr(), &dataset)?;
    eprintln!(
        "catalog {} of {} (dataset {dataset:?}, server pid {}) on {}",
        server.url(),
        folder.display(),
        server.pid(),
        options.bind_ip
    );
    println!(
        "{}",
        page_url(&page, &links::dataset_url(server.addr(), &entry))
    );
    let links = worst_links(folder, &dataset, &server, &entry, &page, worst)?;
    println!("{}", links.terminal());
    output.write(&links)?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
    wait_for_stop(&stop);
    drop(server);
    Ok(ExitCode::SUCCESS)
}

/// The worst frames of the folder's recordings (read from their properties), each linked to its
/// recording and frame on the running server.
fn worst_links(
    folder: &std::path::Path,
    dataset: &str,
    server: &CatalogServer,
    entry: &EntryId,
    page: &str,
    per_metric: usize,
) -> anyhow::Result<CatalogWorst> {
    let recordings = rrd_files(folder)?
        .iter()
        .map(|f| links::read_recording(f))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(CatalogWorst::build(
        dataset,
        &recordings,
        per_metric,
        |r, frame| {
            let segment = links::segment_url(server.url(), entry, &r.recording_id, frame)?;
            Ok(page_url(page, &segment))
        },
    )?)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let options = args.serve.options();
    let output = args.output.checked()?;
    if let Some(folder) = &args.catalog {
        return catalog(folder, &options, args.worst, &output);
    }
    if output != OutputOptions::default() {
        return Err(UsageError("--json, --csv and --markdown go with --catalog".into()).into());
    }
    let bytes = file_bytes(&args.recordings)?;
    let names: Vec<String> = args
        .recordings
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    options.check_size(bytes, &names.join(", "))?;
    for path in &args.recordings {
        check_rrd(path)?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
    let viewer = WebViewer::start(&options)?;
    for path in &args.recordings {
        let forwarded = viewer.forward_rrd(path)?;
        for warning in forwarded.warnings(path) {
            eprintln!("{warning}");
        }
        eprintln!(
            "loaded {} ({} messages)",
            path.display(),
            forwarded.messages
        );
    }
    announce(&viewer, &options);
    wait_for_stop(&stop);
    Ok(ExitCode::SUCCESS)
}
