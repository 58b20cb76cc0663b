//! The viewer's server, driven over real sockets on the loopback interface: message
//! handling, limits, supersession, refinement, several connections, and frames checked
//! against the core renderer.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::Message;
use volcast::camera::Orbit;
use volcast::{presets, Camera, Lighting, RenderOptions, Renderer, Scene, Volume};
use volcast_view::protocol::{split_frame, FrameHeader, Quality};
use volcast_view::{Server, ServerState, ViewConfig};

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

fn volume(n: usize) -> Arc<Volume> {
    Arc::new(volcast::phantom::shepp_logan(n))
}

async fn start(
    config: ViewConfig,
) -> (
    SocketAddr,
    Arc<ServerState>,
    tokio::sync::oneshot::Sender<()>,
) {
    let server = Server::bind(config).await.expect("bind");
    let addr = server.local_addr().unwrap();
    let state = server.state();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(server.run_until(async {
        let _ = rx.await;
    }));
    (addr, state, tx)
}

async fn connect(addr: SocketAddr) -> Ws {
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws"))
        .await
        .expect("connect");
    ws
}

enum Reply {
    Text(serde_json::Value),
    Frame(FrameHeader, Vec<u8>),
}

async fn next(ws: &mut Ws) -> Reply {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(60), ws.next())
            .await
            .expect("a reply within 60 s")
            .expect("socket open")
            .expect("no socket error");
        match m {
            Message::Text(t) => return Reply::Text(serde_json::from_str(t.as_str()).unwrap()),
            Message::Binary(b) => {
                let (h, img) = split_frame(&b).expect("a well-formed frame");
                return Reply::Frame(h, img.to_vec());
            }
            _ => continue,
        }
    }
}

async fn next_text(ws: &mut Ws) -> serde_json::Value {
    match next(ws).await {
        Reply::Text(v) => v,
        Reply::Frame(h, _) => panic!("expected a text message, got frame {h:?}"),
    }
}

async fn next_frame(ws: &mut Ws) -> (FrameHeader, Vec<u8>) {
    match next(ws).await {
        Reply::Frame(h, b) => (h, b),
        Reply::Text(v) => panic!("expected a frame, got {v}"),
    }
}

async fn send(ws: &mut Ws, v: serde_json::Value) {
    ws.send(Message::Text(v.to_string().into())).await.unwrap();
}

fn render_msg(id: u64, size: u32, azimuth: f64) -> serde_json::Value {
    serde_json::json!({
        "type": "render", "id": id, "width": size, "height": size,
        "camera": {"azimuth": azimuth, "elevation": 15.0, "zoom": 1.2},
        "preset": "shepp-logan", "shading": true, "step": 1.0, "format": "png",
    })
}

fn decode_png(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let dec = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// The same view rendered directly with the core, as RGB over black.
fn direct_render(v: &Arc<Volume>, size: u32, azimuth: f64) -> Vec<u8> {
    direct_render_with(v, size, azimuth, presets::preset("shepp-logan").unwrap())
}

fn direct_render_with(
    v: &Arc<Volume>,
    size: u32,
    azimuth: f64,
    tf: volcast::TransferFunction,
) -> Vec<u8> {
    let orbit = Orbit {
        azimuth_deg: azimuth,
        elevation_deg: 15.0,
        zoom: 1.2,
        ..Orbit::default()
    };
    let cam = Camera::orbit(v, &orbit, size, size).unwrap();
    let mut scene = Scene::new(v.clone(), tf);
    scene.lighting = Some(Lighting::default());
    let (frame, _) = Renderer::new()
        .render(&scene, &cam, &RenderOptions::default())
        .unwrap();
    frame
        .to_rgba8(Some([0.0; 3]))
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn info_then_a_full_frame_equal_to_the_core_render() {
    let v = volume(24);
    let (addr, _state, _stop) = start(ViewConfig::new(v.clone(), "builtin:shepp-logan:24")).await;
    let mut ws = connect(addr).await;
    let info = next_text(&mut ws).await;
    assert_eq!(info["type"], "info");
    assert_eq!(info["volume"]["dims"], serde_json::json!([24, 24, 24]));
    let counts: u64 = info["histogram"]["counts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_u64().unwrap())
        .sum();
    assert_eq!(counts, 24 * 24 * 24, "every voxel is in the histogram");
    assert_eq!(info["default_preset"], "shepp-logan");
    assert_eq!(info["features"]["iso"], true);

    // Non-interactive: the first request (no cost estimate yet) gets a preview, then the
    // full frame, which must equal the core's own render of the same view exactly.
    send(&mut ws, render_msg(1, 40, 30.0)).await;
    let mut full = None;
    while full.is_none() {
        let (h, img) = next_frame(&mut ws).await;
        assert_eq!(h.id, 1);
        match h.quality {
            Quality::Preview => assert!(h.width < 40),
            Quality::Full => full = Some((h, img)),
            Quality::Save => panic!("no save was asked for"),
        }
    }
    let (h, img) = full.unwrap();
    assert_eq!((h.width, h.height, h.format.as_str()), (40, 40, "png"));
    let (w, hh, rgb) = decode_png(&img);
    assert_eq!((w, hh), (40, 40));
    assert_eq!(rgb, direct_render(&v, 40, 30.0));
    assert!(rgb.iter().any(|&c| c > 0), "the phantom is visible");

    // A save request gives a PNG of the requested size, full quality, even at once.
    let mut save = render_msg(2, 32, 30.0);
    save["purpose"] = "save".into();
    save["format"] = "jpeg".into();
    send(&mut ws, save).await;
    let (h, img) = next_frame(&mut ws).await;
    assert_eq!(
        (h.id, h.quality, h.format.as_str()),
        (2, Quality::Save, "png")
    );
    assert_eq!(decode_png(&img).2, direct_render(&v, 32, 30.0));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_transfer_function_of_the_server_is_offered_first_and_rendered_by_name() {
    let v = volume(24);
    let tf = volcast::TransferFunction::new(
        "my-ramp",
        volcast::transfer::Domain::Relative,
        vec![[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.5, 0.2, 0.6]],
    )
    .unwrap();
    let mut config = ViewConfig::new(v.clone(), "builtin:shepp-logan:24");
    config.extra_presets.push(tf.clone());
    config.default_preset = "my-ramp".into();
    let (addr, _state, _stop) = start(config).await;
    let mut ws = connect(addr).await;
    let info = next_text(&mut ws).await;
    assert_eq!(info["default_preset"], "my-ramp");
    let presets = info["presets"].as_array().unwrap();
    assert_eq!(presets[0]["name"], "my-ramp");
    assert_eq!(presets[0]["points"], serde_json::json!(tf.points));
    assert!(presets.iter().any(|p| p["name"] == "shepp-logan"));

    let mut msg = render_msg(1, 32, 40.0);
    msg["preset"] = "my-ramp".into();
    msg["purpose"] = "save".into();
    send(&mut ws, msg).await;
    let (h, img) = next_frame(&mut ws).await;
    assert_eq!((h.id, h.quality), (1, Quality::Save));
    let rgb = decode_png(&img).2;
    assert_eq!(rgb, direct_render_with(&v, 32, 40.0, tf));
    assert_ne!(rgb, direct_render(&v, 32, 40.0), "not the built-in preset");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_messages_get_errors_and_the_session_survives() {
    let (addr, state, _stop) = start(ViewConfig::new(volume(16), "builtin:shepp-logan:16")).await;
    let mut ws = connect(addr).await;
    next_text(&mut ws).await; // info
    let bad: Vec<String> = vec![
        "not json".into(),
        "{\"type\":\"render\",\"width\":NaN}".into(),
        r#"{"type":"render","id":5,"width":100000,"height":100000,"preset":"grayscale"}"#.into(),
        r#"{"type":"render","id":6,"width":64,"height":64,"preset":"grayscale","camera":{"zoom":1e300}}"#.into(),
        r#"{"type":"render","id":7,"width":64,"height":64,"preset":"grayscale","step":1e-9}"#.into(),
        r#"{"type":"render","id":8,"width":64,"height":64,"preset":"../../etc/passwd"}"#.into(),
        format!(r#"{{"type":"hello","pad":"{}"}}"#, "x".repeat(100_000)),
        r#"{"type":"render","id":9,"width":8,"height":8,"preset":"grayscale","mode":"iso"}"#.into(),
    ];
    for b in &bad {
        ws.send(Message::Text(b.clone().into())).await.unwrap();
        let e = next_text(&mut ws).await;
        assert_eq!(e["type"], "error", "{b:.80}: {e}");
        assert!(!e["message"].as_str().unwrap().is_empty());
    }
    ws.send(Message::Binary(vec![0u8; 1000].into()))
        .await
        .unwrap();
    let e = next_text(&mut ws).await;
    assert!(e["message"].as_str().unwrap().contains("binary"));

    // Still alive: a valid request renders.
    let mut ok = render_msg(10, 16, 0.0);
    ok["format"] = "auto".into();
    send(&mut ws, ok).await;
    loop {
        let (h, _) = next_frame(&mut ws).await;
        assert_eq!(h.id, 10);
        if h.quality == Quality::Full {
            break;
        }
    }
    assert_eq!(state.active_sessions(), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_is_cut_by_the_rate_limit_without_closing() {
    let mut config = ViewConfig::new(volume(16), "builtin:shepp-logan:16");
    config.limits.max_messages_per_sec = 50;
    let (addr, _state, _stop) = start(config).await;
    let mut ws = connect(addr).await;
    next_text(&mut ws).await;
    for _ in 0..300 {
        ws.send(Message::Text("{\"type\":\"hello\"}".into()))
            .await
            .unwrap();
    }
    let mut rate_errors = 0;
    let mut infos = 0;
    let deadline = Instant::now() + Duration::from_secs(10);
    // 300 hellos sent well within a second: at most 50 are answered (less when the
    // outgoing queue is full), and one error says the rest were dropped.
    while Instant::now() < deadline {
        match tokio::time::timeout(Duration::from_millis(500), ws.next()).await {
            Ok(Some(Ok(Message::Text(t)))) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
                if v["type"] == "info" {
                    infos += 1;
                } else if v["message"]
                    .as_str()
                    .unwrap_or("")
                    .contains("messages in a second")
                {
                    rate_errors += 1;
                }
            }
            Ok(other) => panic!("unexpected {other:?}"),
            Err(_) => break, // quiet for 500 ms: everything was answered
        }
    }
    assert!(rate_errors >= 1, "the flood was reported");
    assert!(
        infos <= 50,
        "{infos} answers to a flood limited to 50 per second"
    );
    // The connection still works.
    send(&mut ws, serde_json::json!({"type": "hello"})).await;
    tokio::time::sleep(Duration::from_millis(1100)).await;
    send(&mut ws, serde_json::json!({"type": "hello"})).await;
    let v = next_text(&mut ws).await;
    assert!(v["type"] == "info" || v["type"] == "error");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn newer_requests_supersede_older_ones() {
    let (addr, _state, _stop) = start(ViewConfig::new(volume(32), "builtin:shepp-logan:32")).await;
    let mut ws = connect(addr).await;
    next_text(&mut ws).await;
    // 40 requests in a burst; each 160² frame takes far longer to render than a message
    // takes to arrive, so most are replaced before the worker is free.
    let n = 40u64;
    for id in 1..=n {
        let mut m = render_msg(id, 160, id as f64 * 3.0);
        m["budget_ms"] = 10_000.0.into(); // full frames only, after the first
        send(&mut ws, m).await;
    }
    let mut frames = Vec::new();
    loop {
        let (h, _) = next_frame(&mut ws).await;
        let done = h.id == n && h.quality == Quality::Full;
        frames.push(h);
        if done {
            break;
        }
    }
    let ids: Vec<u64> = frames.iter().map(|h| h.id).collect();
    assert!(ids.windows(2).all(|w| w[0] <= w[1]), "in order: {ids:?}");
    let rendered: std::collections::BTreeSet<u64> = ids.iter().copied().collect();
    assert!(
        (rendered.len() as u64) < n / 2,
        "most requests were dropped, not queued: rendered {rendered:?}"
    );
    let last = frames.last().unwrap();
    assert!(
        last.superseded >= n - rendered.len() as u64 - 1,
        "{}",
        last.superseded
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_newer_request_cancels_a_slow_full_frame() {
    let (addr, state, _stop) = start(ViewConfig::new(volume(32), "builtin:shepp-logan:32")).await;
    let mut ws = connect(addr).await;
    next_text(&mut ws).await;
    // A full frame that takes seconds: the reference engine, 1536², a quarter-voxel step.
    let mut slow = render_msg(1, 1536, 0.0);
    slow["engine"] = "reference".into();
    slow["step"] = 0.25.into();
    send(&mut ws, slow).await;
    // Without a cost model yet the server first sends a small preview of it.
    let (h, _) = next_frame(&mut ws).await;
    assert_eq!((h.id, h.quality, h.cancelled), (1, Quality::Preview, 0));
    // Then it starts the full frame; a newer request arrives meanwhile.
    let t = std::time::Instant::now();
    while state.renders_in_progress() == 0 {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the full frame never started"
        );
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    send(&mut ws, render_msg(2, 64, 40.0)).await;
    // The slow frame is dropped: the next frame is the new view, and says so.
    let (h, img) = next_frame(&mut ws).await;
    assert_eq!(h.id, 2, "{h:?}");
    assert_eq!(h.cancelled, 1, "{h:?}");
    if h.quality == Quality::Full {
        let (w, hh, px) = decode_png(&img);
        assert_eq!((w, hh), (64, 64));
        assert_eq!(px, direct_render(&volume(32), 64, 40.0));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn interactive_requests_get_previews_then_the_full_frame_when_input_pauses() {
    let mut config = ViewConfig::new(volume(32), "builtin:shepp-logan:32");
    config.idle_ms = 100;
    let (addr, _state, _stop) = start(config).await;
    let mut ws = connect(addr).await;
    next_text(&mut ws).await;
    // Teach the planner the cost with one full frame, then ask for an impossible budget.
    send(&mut ws, render_msg(1, 128, 0.0)).await;
    loop {
        if next_frame(&mut ws).await.0.quality == Quality::Full {
            break;
        }
    }
    let mut m = render_msg(2, 128, 10.0);
    m["interactive"] = true.into();
    m["budget_ms"] = 1.0.into();
    send(&mut ws, m).await;
    let (p, _) = next_frame(&mut ws).await;
    assert_eq!((p.id, p.quality), (2, Quality::Preview));
    assert!(p.width < 128 && p.request_width == 128, "{p:?}");
    let (f, img) = next_frame(&mut ws).await;
    assert_eq!((f.id, f.quality, f.width), (2, Quality::Full, 128));
    assert_eq!(decode_png(&img).0, 128);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn several_tabs_work_at_once_and_closing_frees_them() {
    let (addr, state, _stop) = start(ViewConfig::new(volume(16), "builtin:shepp-logan:16")).await;
    let mut tabs = Vec::new();
    for _ in 0..3 {
        let mut ws = connect(addr).await;
        next_text(&mut ws).await;
        tabs.push(ws);
    }
    assert_eq!(state.active_sessions(), 3);
    for (i, ws) in tabs.iter_mut().enumerate() {
        send(ws, render_msg(100 + i as u64, 24, i as f64 * 40.0)).await;
    }
    for (i, ws) in tabs.iter_mut().enumerate() {
        loop {
            let (h, _) = next_frame(ws).await;
            assert_eq!(h.id, 100 + i as u64, "each tab gets its own frames");
            if h.quality == Quality::Full {
                break;
            }
        }
    }
    // Close two tabs (one politely, one by dropping the connection).
    tabs.pop().unwrap().close(None).await.unwrap();
    drop(tabs.pop());
    let t = Instant::now();
    while state.active_sessions() != 1 && t.elapsed() < Duration::from_secs(10) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(state.active_sessions(), 1);
    assert_eq!(state.sessions_opened(), 3);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn too_many_connections_are_refused() {
    let mut config = ViewConfig::new(volume(8), "builtin:shepp-logan:8");
    config.max_sessions = 2;
    let (addr, _state, _stop) = start(config).await;
    let _a = connect(addr).await;
    let _b = connect(addr).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    let r = tokio_tungstenite::connect_async(format!("ws://{addr}/ws")).await;
    assert!(r.is_err(), "a third connection is refused");
}

async fn http_get(addr: SocketAddr, path: &str) -> String {
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    s.write_all(
        format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .await
    .unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).await.unwrap();
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serves_only_its_page() {
    let (addr, _state, _stop) = start(ViewConfig::new(volume(8), "builtin:shepp-logan:8")).await;
    let page = http_get(addr, "/").await;
    assert!(page.starts_with("HTTP/1.1 200"), "{page:.100}");
    assert!(page.contains("<canvas id=\"view\""));
    assert!(http_get(addr, "/viewer.js").await.contains("volcastViewer"));
    for path in [
        "/Cargo.toml",
        "/../Cargo.toml",
        "/etc/passwd",
        "/assets/index.html",
        "/%2e%2e/Cargo.toml",
    ] {
        let r = http_get(addr, path).await;
        assert!(r.starts_with("HTTP/1.1 404"), "{path}: {r:.80}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn isosurface_and_crop_box_reach_the_core() {
    let v = volume(24);
    let (addr, _state, _stop) = start(ViewConfig::new(v.clone(), "builtin:shepp-logan:24")).await;
    let mut ws = connect(addr).await;
    next_text(&mut ws).await;
    let mut m = render_msg(1, 32, 30.0);
    m["mode"] = "iso".into();
    m["iso_value"] = 40.0.into();
    // The lower half of x: voxels 0..=11 of 24, i.e. the index range [-0.5, 11.5].
    m["crop"] = serde_json::json!([[0.0, 0.5], [0.0, 1.0], [0.0, 1.0]]);
    m["budget_ms"] = 10_000.0.into();
    send(&mut ws, m).await;
    let img = loop {
        let (h, img) = next_frame(&mut ws).await;
        if h.quality == Quality::Full {
            break img;
        }
    };
    let orbit = Orbit {
        azimuth_deg: 30.0,
        elevation_deg: 15.0,
        zoom: 1.2,
        ..Orbit::default()
    };
    let cam = Camera::orbit(&v, &orbit, 32, 32).unwrap();
    let mut scene = Scene::new(v.clone(), presets::preset("shepp-logan").unwrap());
    scene.lighting = Some(Lighting::default());
    scene.mode = volcast::Mode::Isosurface { value: 40.0 };
    scene.clip.crop = Some([[-0.5, 11.5], [-0.5, 23.5], [-0.5, 23.5]]);
    let (frame, _) = Renderer::new()
        .render(&scene, &cam, &RenderOptions::default())
        .unwrap();
    let want: Vec<u8> = frame
        .to_rgba8(Some([0.0; 3]))
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    let got = decode_png(&img).2;
    assert_eq!(got, want);
    scene.clip.crop = None;
    let (uncropped, _) = Renderer::new()
        .render(&scene, &cam, &RenderOptions::default())
        .unwrap();
    assert_ne!(uncropped, frame, "the crop box changes the image");
}
