//! Load test: N concurrent clients on the loopback interface send camera updates as a
//! dragging user would (interactive requests at a fixed rate), for a bounded time, and
//! the frame rate and latency distribution are reported.
//!
//! The small run is part of the test suite (it asserts only correctness: no errors, every
//! client served, the final view arrives). The measured run is ignored by default:
//!
//! ```text
//! VIEW_LOAD_CLIENTS=4 VIEW_LOAD_SECONDS=10 VIEW_LOAD_SIZE=256 VIEW_LOAD_VOLUME=128 \
//!   cargo test --release -p volcast-view --test load -- --ignored --nocapture
//! ```

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::Message;
use volcast_view::protocol::{split_frame, Quality};
use volcast_view::{Server, ViewConfig};

struct ClientReport {
    sent: u64,
    frames: u64,
    previews: u64,
    fulls: u64,
    errors: Vec<String>,
    /// Request sent → its frame received, in ms, for every frame.
    latencies: Vec<f64>,
    final_view_arrived: bool,
}

struct Load {
    clients: usize,
    seconds: f64,
    size: u32,
    volume: usize,
    rate_hz: f64,
}

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

async fn client(addr: SocketAddr, index: usize, load: &Load) -> ClientReport {
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws"))
        .await
        .expect("connect");
    let (mut tx, mut rx) = ws.split();
    let mut report = ClientReport {
        sent: 0,
        frames: 0,
        previews: 0,
        fulls: 0,
        errors: Vec::new(),
        latencies: Vec::new(),
        final_view_arrived: false,
    };
    let mut sent_at: HashMap<u64, Instant> = HashMap::new();
    let msg = |id: u64, interactive: bool| {
        serde_json::json!({
            "type": "render", "id": id, "width": load.size, "height": load.size,
            "camera": {"azimuth": index as f64 * 45.0 + id as f64 * 2.0, "elevation": 20.0},
            "preset": "shepp-logan", "shading": true, "interactive": interactive,
        })
        .to_string()
    };
    let start = Instant::now();
    let end = start + Duration::from_secs_f64(load.seconds);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / load.rate_hz));
    let mut id = 0u64;
    let mut final_id = None;
    // Hard stop: the drag time plus 30 s for the final frame.
    let hard_stop = end + Duration::from_secs(30);
    loop {
        if Instant::now() > hard_stop {
            report
                .errors
                .push("the final view did not arrive within 30 s".into());
            break;
        }
        tokio::select! {
            _ = tick.tick(), if final_id.is_none() => {
                id += 1;
                let interactive = Instant::now() < end;
                sent_at.insert(id, Instant::now());
                tx.send(Message::Text(msg(id, interactive).into())).await.expect("send");
                report.sent += 1;
                if !interactive {
                    final_id = Some(id);
                }
            }
            m = rx.next() => {
                let Some(Ok(m)) = m else {
                    report.errors.push("connection closed".into());
                    break;
                };
                match m {
                    Message::Binary(b) => {
                        let (h, _) = split_frame(&b).expect("well-formed frame");
                        report.frames += 1;
                        match h.quality {
                            Quality::Preview => report.previews += 1,
                            _ => report.fulls += 1,
                        }
                        if let Some(t) = sent_at.get(&h.id) {
                            report.latencies.push(t.elapsed().as_secs_f64() * 1e3);
                        }
                        sent_at.retain(|&k, _| k >= h.id);
                        if Some(h.id) == final_id && h.quality == Quality::Full {
                            report.final_view_arrived = true;
                            break;
                        }
                    }
                    Message::Text(t) => {
                        let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
                        if v["type"] == "error" {
                            report.errors.push(v["message"].to_string());
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    let _ = tx.close().await;
    report
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

async fn run(load: Load) -> Vec<ClientReport> {
    let volume = Arc::new(volcast::phantom::shepp_logan(load.volume));
    let config = ViewConfig::new(volume, "builtin:shepp-logan");
    assert!(config.host.is_loopback(), "the load test stays on loopback");
    let server = Server::bind(config).await.expect("bind");
    let addr = server.local_addr().unwrap();
    let state = server.state();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let handle = tokio::spawn(server.run_until(async {
        let _ = stop_rx.await;
    }));
    let load = Arc::new(load);
    let t = Instant::now();
    let tasks: Vec<_> = (0..load.clients)
        .map(|i| {
            let load = load.clone();
            tokio::spawn(async move { client(addr, i, &load).await })
        })
        .collect();
    let mut reports = Vec::new();
    for task in tasks {
        reports.push(task.await.expect("client task"));
    }
    let wall = t.elapsed().as_secs_f64();
    // Closed connections free their sessions.
    let t = Instant::now();
    while state.active_sessions() > 0 && t.elapsed() < Duration::from_secs(10) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(state.active_sessions(), 0, "every session was freed");
    let _ = stop_tx.send(());
    let _ = handle.await;

    let mut all: Vec<f64> = reports.iter().flat_map(|r| r.latencies.clone()).collect();
    all.sort_by(f64::total_cmp);
    let frames: u64 = reports.iter().map(|r| r.frames).sum();
    let sent: u64 = reports.iter().map(|r| r.sent).sum();
    let previews: u64 = reports.iter().map(|r| r.previews).sum();
    let errors: usize = reports.iter().map(|r| r.errors.len()).sum();
    println!(
        "load: {} clients × {:.0} s at {} Hz, {}² frames of a {}³ phantom, engine {}",
        load.clients,
        load.seconds,
        load.rate_hz,
        load.size,
        load.volume,
        volcast::RenderOptions::default().engine.name()
    );
    println!(
        "load: {sent} requests, {frames} frames ({previews} previews) in {wall:.1} s = {:.1} frames/s in all, {:.1} per client; {errors} errors",
        frames as f64 / wall,
        frames as f64 / wall / load.clients as f64
    );
    println!(
        "load: latency request→frame ms: p50 {:.1}, p90 {:.1}, p99 {:.1}, max {:.1}",
        percentile(&all, 0.5),
        percentile(&all, 0.9),
        percentile(&all, 0.99),
        all.last().copied().unwrap_or(f64::NAN)
    );
    reports
}

fn check(reports: &[ClientReport]) {
    for (i, r) in reports.iter().enumerate() {
        assert!(r.errors.is_empty(), "client {i}: {:?}", r.errors);
        assert!(r.frames > 0, "client {i} got no frame");
        assert!(
            r.final_view_arrived,
            "client {i}: the final view never came"
        );
        assert!(
            r.frames <= r.sent * 2,
            "client {i}: at most a preview and a full frame per request"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn small_load_is_served_without_errors() {
    let reports = run(Load {
        clients: 3,
        seconds: 1.5,
        size: 64,
        volume: 32,
        rate_hz: 30.0,
    })
    .await;
    check(&reports);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "measurement: run with --ignored --nocapture (see the file's header)"]
async fn measured_load() {
    let reports = run(Load {
        clients: env("VIEW_LOAD_CLIENTS", 4usize).clamp(1, 64),
        seconds: env("VIEW_LOAD_SECONDS", 10.0f64).clamp(0.5, 120.0),
        size: env("VIEW_LOAD_SIZE", 256u32).clamp(16, 1024),
        volume: env("VIEW_LOAD_VOLUME", 128usize).clamp(8, 256),
        rate_hz: env("VIEW_LOAD_RATE", 30.0f64).clamp(1.0, 120.0),
    })
    .await;
    check(&reports);
}
