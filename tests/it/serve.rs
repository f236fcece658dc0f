//! `esd-replay serve` (issue #13 item 4): the Rerun web viewer's page and Wasm over HTTP from
//! 127.0.0.1 with their content types, the gRPC server beside it, nothing reachable on another
//! address without --bind, refusals of recordings a browser cannot hold, and a real browser
//! (headless Chromium) that shows the endoscope view with its confidence overlay and logs no
//! console error but the known offline ones — skipped with a message where Chromium is missing,
//! required where `ESD_REPLAY_REQUIRE_BROWSER=1` (.ci/run).

use crate::common;

use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use common::{Server, bin, free_port, python_script, run_ok, serve_until};

/// A replay of a small recording, as `.rrd`.
fn replay_rrd(dir: &Path, extra: &[&str]) -> PathBuf {
    replay_rrd_as(dir, "rec.rrd", extra)
}

/// The last frame of the small recording (20 frames; odd frames are not annotated).
const LAST_FRAME: u32 = 19;

/// A replay of the small recording (`DIR/rec.mcap`, written again) as `DIR/NAME`.
fn replay_rrd_as(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let rec = dir.join("rec.mcap");
    run_ok(
        bin()
            .arg("synth")
            .arg("-o")
            .arg(&rec)
            .args([
                "--frames", "20", "--fps", "5", "--size", "320x256", "--seed", "5",
            ])
            .args(["--annotate-every", "0.4"]),
    );
    let rrd = dir.join(name);
    run_ok(
        bin()
            .arg("replay")
            .arg(&rec)
            .arg("-o")
            .arg(&rrd)
            .args(["--workers", "2"])
            .args(extra),
    );
    rrd
}

/// Starts `serve` and reads the URL it prints once the recordings are loaded.
fn serve(args: &[&std::ffi::OsStr]) -> Server {
    serve_until(bin().arg("serve").args(args), "serving on")
}

fn get(url: &str) -> (String, Vec<u8>) {
    let mut response = ureq::get(url).call().unwrap();
    assert_eq!(response.status(), 200, "{url}");
    let content_type = response
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_owned())
        .unwrap_or_default();
    let body = response
        .body_mut()
        .with_config()
        .limit(256 << 20)
        .read_to_vec()
        .unwrap();
    (content_type, body)
}

/// Bugs caught: the page or the Wasm not served (a build without the viewer's assets), served
/// with content types a browser refuses (Wasm streaming compilation needs application/wasm), the
/// URL not pointing the page at the gRPC server. (Nothing listening beyond 127.0.0.1 without
/// --bind: `serve_is_unreachable_beyond_loopback_without_bind`.)
#[test]
fn serve_hosts_the_page_and_the_wasm_on_loopback() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = replay_rrd(dir.path(), &["--backend", "mock"]);
    let grpc = free_port();
    let grpc_arg = grpc.to_string();
    let server = serve(&[
        rrd.as_os_str(),
        "--port".as_ref(),
        "0".as_ref(),
        "--grpc-port".as_ref(),
        grpc_arg.as_ref(),
    ]);
    let (base, query) = server.url.split_once("/?").unwrap();
    assert!(base.starts_with("http://127.0.0.1:"), "{}", server.url);
    assert_eq!(
        query,
        format!("url=rerun%2Bhttp%3A%2F%2F127%2E0%2E0%2E1%3A{grpc}%2Fproxy")
    );
    assert!(server.stderr.contains("127.0.0.1"), "{}", server.stderr);

    let (page_type, page) = get(&format!("{base}/"));
    assert_eq!(page_type, "text/html");
    let page = String::from_utf8(page).unwrap();
    assert!(
        page.contains("re_viewer_bg.wasm"),
        "the page loads the viewer"
    );
    let (js_type, js) = get(&format!("{base}/re_viewer.js"));
    assert_eq!(js_type, "text/javascript");
    assert!(!js.is_empty());
    let (wasm_type, wasm) = get(&format!("{base}/re_viewer_bg.wasm"));
    assert_eq!(wasm_type, "application/wasm");
    assert!(wasm.starts_with(b"\0asm"), "a WebAssembly module");
    assert!(wasm.len() > 1 << 20);

    // the gRPC server the URL names listens on loopback
    TcpStream::connect(("127.0.0.1", grpc)).expect("gRPC server on 127.0.0.1");
}

/// The page's and the gRPC server's ports of a running `serve`.
fn ports(server: &Server) -> (u16, u16) {
    let (base, query) = server.url.split_once("/?").unwrap();
    let page = base.rsplit(':').next().unwrap().parse().unwrap();
    let grpc = query
        .rsplit("%3A")
        .next()
        .and_then(|rest| rest.split('%').next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no gRPC port in {}", server.url));
    (page, grpc)
}

/// `serve` of `rrd` on free ports, with `--bind ADDR` when given.
fn serve_bound(rrd: &Path, bind: Option<&str>) -> Server {
    let grpc = free_port().to_string();
    let mut args: Vec<&std::ffi::OsStr> = vec![
        rrd.as_os_str(),
        "--port".as_ref(),
        "0".as_ref(),
        "--grpc-port".as_ref(),
        grpc.as_ref(),
    ];
    if let Some(addr) = bind {
        args.extend([std::ffi::OsStr::new("--bind"), addr.as_ref()]);
    }
    serve(&args)
}

fn reachable(ip: IpAddr, port: u16) -> bool {
    TcpStream::connect_timeout(&SocketAddr::new(ip, port), Duration::from_secs(5)).is_ok()
}

/// Asserts that neither of a default `serve`'s ports is reachable on `ip`.
fn assert_unreachable_on(ip: IpAddr, server: &Server) {
    let (page, grpc) = ports(server);
    assert!(
        reachable(Ipv4Addr::LOCALHOST.into(), page),
        "the page is not even on 127.0.0.1:{page}"
    );
    assert!(
        !reachable(ip, page),
        "the page is reachable on {ip}:{page} without --bind"
    );
    assert!(
        !reachable(ip, grpc),
        "the gRPC server is reachable on {ip}:{grpc} without --bind"
    );
}

/// This machine's first address that is not loopback (to check nothing listens there).
fn local_non_loopback_ip() -> Option<IpAddr> {
    // the address a UDP socket would send from (no packet is sent)
    let socket = std::net::UdpSocket::bind("0.0.0.0:0").ok()?;
    socket.connect("192.0.2.1:9").ok()?;
    let ip = socket.local_addr().ok()?.ip();
    (!ip.is_loopback()).then_some(ip)
}

/// The address the namespace's veth end gets (RFC 2544's benchmarking range: nobody's network).
const NAMESPACE_IP: Ipv4Addr = Ipv4Addr::new(198, 18, 0, 1);

/// Moves the calling thread (only it: network namespaces are per thread, and the processes it
/// starts inherit its own) into a new network namespace with loopback up and a veth pair, one end
/// at `NAMESPACE_IP`. Err says why it could not (not root, no `ip`, no veth).
fn enter_network_namespace_with_veth() -> Result<(), String> {
    // SAFETY: unshare(2) takes no pointers; CLONE_NEWNET affects the calling thread alone.
    if unsafe { libc::unshare(libc::CLONE_NEWNET) } != 0 {
        return Err(format!(
            "unshare(CLONE_NEWNET): {} (needs root or CAP_SYS_ADMIN)",
            std::io::Error::last_os_error()
        ));
    }
    let addr = format!("{NAMESPACE_IP}/24");
    for args in [
        &["link", "set", "lo", "up"][..],
        &[
            "link", "add", "esd0", "type", "veth", "peer", "name", "esd1",
        ],
        &["addr", "add", &addr, "dev", "esd0"],
        &["link", "set", "esd0", "up"],
        &["link", "set", "esd1", "up"],
    ] {
        let out = Command::new("ip")
            .args(args)
            .output()
            .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
        if !out.status.success() {
            return Err(format!(
                "ip {}: {}",
                args.join(" "),
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
    }
    Ok(())
}

/// Bug caught: the page or the gRPC server listening beyond 127.0.0.1 without --bind (the
/// room's network reaching a recording meant for this machine's browsers). Checked on an address
/// other than loopback that surely exists — a veth interface in a network namespace of this
/// test's own (root), where `--bind 0.0.0.0` must reach both ports (so the check can fail) and
/// the default neither — and on this machine's own other address where it has one. What could
/// not be checked is said in the output ("skipped ...").
#[test]
fn serve_is_unreachable_beyond_loopback_without_bind() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = replay_rrd(dir.path(), &["--backend", "mock"]);

    let host_ip = local_non_loopback_ip();
    match host_ip {
        Some(ip) => {
            assert_unreachable_on(ip, &serve_bound(&rrd, None));
            eprintln!("checked on {ip} (this machine's address)");
        }
        None => eprintln!("skipped on this machine's addresses: it has none but loopback"),
    }

    // in a thread of its own: the namespace is that thread's (the test's threads keep theirs)
    let namespace = std::thread::spawn(move || {
        enter_network_namespace_with_veth()?;
        let ip = IpAddr::V4(NAMESPACE_IP);
        let open = serve_bound(&rrd, Some("0.0.0.0"));
        let (page, grpc) = ports(&open);
        assert!(
            reachable(ip, page) && reachable(ip, grpc),
            "with --bind 0.0.0.0 the page ({page}) and the gRPC server ({grpc}) should be \
             reachable on {ip}: the namespace's address does not work, the check would prove \
             nothing"
        );
        drop(open);
        assert_unreachable_on(ip, &serve_bound(&rrd, None));
        Ok::<(), String>(())
    })
    .join()
    .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
    match namespace {
        Ok(()) => eprintln!("checked on {NAMESPACE_IP} (veth in a network namespace)"),
        Err(why) if host_ip.is_some() => eprintln!("skipped in a network namespace: {why}"),
        Err(why) => eprintln!(
            "skipped: NOTHING checked beyond loopback (no address here but loopback, and no \
             network namespace: {why})"
        ),
    }
}

/// Bugs caught: a recording larger than a 32-bit Wasm viewer holds served anyway (the tab dies
/// out of memory) or refused without saying what to do (--split, --log-every); one larger than
/// --memory-limit served with its oldest data silently dropped by the server.
#[test]
fn serve_refuses_recordings_a_browser_cannot_hold() {
    let dir = tempfile::tempdir().unwrap();
    // a sparse file of 3 GiB: only its size is looked at before it is refused
    let big = dir.path().join("big.rrd");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(3 << 30)
        .unwrap();
    let o = bin()
        .arg("serve")
        .arg(&big)
        .args(["--grpc-port", &free_port().to_string()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("too large for the web viewer"), "{err}");
    assert!(
        err.contains("--split") && err.contains("--log-every"),
        "{err}"
    );

    let rrd = replay_rrd(dir.path(), &["--backend", "mock"]);
    let o = bin()
        .arg("serve")
        .arg(&rrd)
        .args([
            "--memory-limit",
            "1kB",
            "--grpc-port",
            &free_port().to_string(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("raise --memory-limit"), "{err}");

    // replay --serve-web estimates what it would log, and refuses before the run
    let o = bin()
        .arg("replay")
        .arg(dir.path().join("rec.mcap"))
        .args(["--backend", "mock", "--serve-web", "--memory-limit", "1kB"])
        .args(["--grpc-port", &free_port().to_string()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("raise --memory-limit"), "{err}");
}

/// Bugs caught: a page that does not start in a real browser (Wasm refused, assets missing, a
/// console error: a failed load from this server, a viewer error such as an undecodable image), a
/// page not pointed at the gRPC server or a server that does not feed it (an empty viewer), a
/// recording served without its blueprint (no endoscope view), the confidence overlay missing
/// from the view (not logged, wrong entity, hidden by the blueprint), drawn in colours other than
/// JET's or at an opacity other than --opacity's.
///
/// The overlay is what the page shows with it and not without: the same replay twice, as is and
/// with `--opacity 0` (entity, transform and so the view's zoom unchanged: a replay without the
/// entity zooms a fraction of a pixel differently and resamples the whole frame), each served and
/// paused on the same frame (unannotated: the ground truth's overlay is cleared there). Every
/// pixel that differs must be a JET colour blended over the frame (in linear light, as the viewer
/// blends) at up to 0.55; the frame, the trajectories, the margin and the tips are in both and
/// cancel out (the old colour rule took the ground truth's green, the margin's yellow and the
/// grasper's cyan for the overlay, and the grasper's tip alone passed it). Each page is judged
/// only once it has settled and, after its time cursor went to frame 0 and back (each move waited
/// for until drawn), shows the same picture again: on a loaded machine the viewer draws a frame in
/// seconds, and two equal screenshots may only mean it has not drawn since.
#[test]
fn chromium_shows_the_endoscope_view_with_its_overlays() {
    if !common::chromium_available("the web viewer's browser test") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let with = replay_rrd_as(dir.path(), "with.rrd", &["--backend", "tract"]);
    let without = replay_rrd_as(
        dir.path(),
        "without.rrd",
        &["--backend", "tract", "--opacity", "0"],
    );
    let (with, without) = (serve_bound(&with, None), serve_bound(&without, None));
    let shots = common::browser_shots(dir.path(), "");
    let frame = LAST_FRAME.to_string();
    let stats: serde_json::Value = serde_json::from_str(&python_script(
        "web_viewer.py",
        &[
            with.url.as_ref(),
            without.url.as_ref(),
            shots.as_os_str(),
            "--frame".as_ref(),
            frame.as_ref(),
            // per page, a bound on polls: the Wasm compiles and the data streams in on shared cores
            "--timeout-s".as_ref(),
            "540".as_ref(),
        ],
    ))
    .unwrap();
    eprintln!("{stats}");
    if let Some(keep) = std::env::var_os("ESD_REPLAY_SCREENSHOT") {
        std::fs::copy(shots.join("with.png"), keep).unwrap();
    }
    for name in ["with", "without"] {
        let page = &stats["pages"][name];
        assert_eq!(
            page["ready"], true,
            "the page {name} the overlay never showed frame {LAST_FRAME} still: {}",
            page["note"]
        );
        assert_eq!(page["frame_shown"], LAST_FRAME, "{name}: {page}");
        // Allowed (tests/python/web_viewer.py's OFFLINE_HOSTS, each with why it is benign): the
        // page's own requests to the Internet, unreachable here — Google Fonts' stylesheet
        // (fonts.googleapis.com), the viewer's usage analytics (tel.rerun.io), the welcome
        // screen's examples (app.rerun.io) — and the Wasm's second log of each such failed
        // fetch ("TypeError: Failed to fetch"). Anything else fails: a request to this server
        // refused, a viewer error, an uncaught exception.
        eprintln!(
            "page {name} the overlay: console errors allowed as offline: {}",
            page["allowed_console_errors"]
        );
        let unexpected: Vec<&str> = page["unexpected_console_errors"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|e| e.as_str())
            .collect();
        assert!(
            unexpected.is_empty(),
            "console errors on the page {name} the overlay, beyond the known offline ones:\n{}",
            unexpected.join("\n")
        );
        let tissue = page["tissue_fraction"].as_f64().unwrap();
        assert!(
            tissue > 0.02,
            "no endoscope image on screen ({name}): {page}"
        );
        assert!(page["distinct_colours"].as_u64().unwrap() > 500, "{page}");
    }
    let o = &stats["overlay"];
    let (changed, jet) = (
        o["changed_px"].as_u64().unwrap(),
        o["jet_px"].as_u64().unwrap(),
    );
    // this frame's overlay: 6355 pixels differ, 6306 of them JET blends, 3498 at an opacity of
    // 0.25 or more (confidence 0.28 at 0.55), on Chromium 1600 x 1000
    let visible = o["visible_jet_px"].as_u64().unwrap();
    assert!(
        visible >= 1000,
        "no JET confidence overlay on screen: {changed} pixels differ with and without it, {jet} \
         of them JET blends, {visible} plainly visible (1000 wanted): {o}"
    );
    assert!(
        o["jet_share"].as_f64().unwrap() >= 0.95,
        "what the overlay changes is not a JET blend: {jet} of {changed} pixels are (95% wanted; \
         opacity 50th/99th percentile {}; the others within {} (y0, y1, x0, x1), magenta in \
         diff.png, kept with ESD_REPLAY_BROWSER_SHOTS=DIR): {o}",
        o["opacity_p50_p99"],
        o["other_box"]
    );
    let opacity = o["opacity_p50_p99"][1].as_f64().unwrap();
    assert!(
        (0.45..=0.65).contains(&opacity),
        "the overlay is not blended at --opacity 0.55: {opacity} at most (99th percentile): {o}"
    );
}

/// Bug caught: `serve` of an `.rrd` whose endoscope view is H.265 video (a replay for the native
/// viewer keeps it as recorded) silently shows an empty view in browsers without H.265 (Linux
/// Chromium, Firefox): it warns once, in one line naming the file, the entity and what to do
/// (replay with --serve-web, or --video h264), and still serves the rest; an H.264 stream, which
/// every browser plays, gets no warning.
#[test]
fn serve_warns_once_of_h265_video_the_web_viewer_cannot_play() {
    let dir = tempfile::tempdir().unwrap();
    for codec in ["H265", "H264"] {
        let rrd = dir.path().join(format!("{codec}.rrd"));
        python_script(
            "write_video_rrd.py",
            &[rrd.as_os_str(), "--codec".as_ref(), codec.as_ref()],
        );
        let server = serve_bound(&rrd, None);
        let warnings: Vec<&str> = server
            .stderr
            .lines()
            .filter(|l| l.starts_with("warning:"))
            .collect();
        if codec == "H264" {
            assert!(warnings.is_empty(), "{}", server.stderr);
            continue;
        }
        assert_eq!(warnings.len(), 1, "{}", server.stderr);
        let warning = warnings[0];
        for needed in [
            &format!("{}:", rrd.display()),
            "/endoscope/image is H265 video",
            "--serve-web",
            "--video h264",
        ] {
            assert!(warning.contains(needed), "{needed:?} missing: {warning}");
        }
        assert!(server.url.starts_with("http://"), "still served");
    }
}
