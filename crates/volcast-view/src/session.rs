//! One WebSocket connection: a reader that validates messages, a render worker that
//! always takes the newest request, and a writer.
//!
//! Supersession: the reader puts each valid view request into a `watch` slot, which holds
//! only the newest; the worker takes whatever is there when it is free, so requests that
//! arrive during a render replace each other and only the last is rendered. Save requests
//! go through a separate queue of two and are never dropped silently. A view render in
//! progress (a slow full-quality frame, say) is cancelled as soon as a newer request
//! arrives, so the user never waits for a view they have already left.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::ws::{Message, WebSocket};
use futures_util::{SinkExt, StreamExt};
use tokio::sync::{mpsc, watch};
use volcast::{Camera, Lighting, Scene};

use crate::encode;
use crate::planner::Planner;
use crate::protocol::{self, ClientMsg, FrameHeader, Purpose, Quality, RenderRequest};
use crate::{log, ServerError, ServerState};

/// Outgoing messages waiting for the socket; senders wait for room, so a client that
/// does not read stops being read (TCP back-pressure) instead of growing a queue, and at
/// most this many encoded frames wait per connection.
const OUT_QUEUE: usize = 2;
/// Save requests waiting; more are refused with an error.
const SAVE_QUEUE: usize = 2;
/// Log lines about bad messages per connection before they are only counted.
const MAX_LOGGED_ERRORS: u64 = 10;

struct Pending {
    req: RenderRequest,
    arrived: Instant,
}

#[derive(Default)]
struct Counters {
    messages: AtomicU64,
    view_requests: AtomicU64,
    taken: AtomicU64,
    frames: AtomicU64,
    errors: AtomicU64,
    /// View renders stopped part-way because a newer request arrived.
    cancelled: AtomicU64,
}

impl Counters {
    fn superseded(&self) -> u64 {
        self.view_requests
            .load(Ordering::Relaxed)
            .saturating_sub(self.taken.load(Ordering::Relaxed))
    }
}

struct ActiveGuard(Arc<ServerState>);

impl Drop for ActiveGuard {
    fn drop(&mut self) {
        self.0.active.fetch_sub(1, Ordering::SeqCst);
    }
}

fn error_text(id: Option<u64>, message: &str) -> Message {
    Message::Text(
        serde_json::json!({"type": "error", "id": id, "message": message})
            .to_string()
            .into(),
    )
}

pub(crate) async fn run(socket: WebSocket, state: Arc<ServerState>) {
    state.active.fetch_add(1, Ordering::SeqCst);
    let session = state.opened.fetch_add(1, Ordering::SeqCst) + 1;
    let _guard = ActiveGuard(state.clone());
    log(&format!(
        "session {session} opened ({} open)",
        state.active_sessions()
    ));

    let (mut sink, mut stream) = socket.split();
    let (out_tx, mut out_rx) = mpsc::channel::<Message>(OUT_QUEUE);
    let (req_tx, req_rx) = watch::channel::<Option<Arc<Pending>>>(None);
    let (save_tx, save_rx) = mpsc::channel::<Arc<Pending>>(SAVE_QUEUE);
    let counters = Arc::new(Counters::default());

    let writer = tokio::spawn(async move {
        while let Some(m) = out_rx.recv().await {
            if sink.send(m).await.is_err() {
                break;
            }
        }
        let _ = sink.close().await;
    });
    let _ = out_tx
        .send(Message::Text(state.info_json.clone().into()))
        .await;
    let worker = tokio::spawn(worker(
        state.clone(),
        req_rx,
        save_rx,
        out_tx.clone(),
        counters.clone(),
    ));

    let limits = state.config.limits.clone();
    let mut window = Instant::now();
    let mut in_window = 0u32;
    let mut told_rate = false;
    while let Some(msg) = stream.next().await {
        let msg = match msg {
            Ok(m) => m,
            Err(e) => {
                log(&format!("session {session}: connection error: {e}"));
                break;
            }
        };
        let text = match msg {
            Message::Text(t) => t,
            Message::Binary(_) => {
                let msg = "binary messages are not understood; send JSON text";
                reject(&out_tx, session, &counters, None, msg).await;
                continue;
            }
            Message::Close(_) => break,
            Message::Ping(_) | Message::Pong(_) => continue,
        };
        counters.messages.fetch_add(1, Ordering::Relaxed);
        // Flood control: at most max_messages_per_sec per second are looked at.
        if window.elapsed() >= Duration::from_secs(1) {
            window = Instant::now();
            in_window = 0;
            told_rate = false;
        }
        in_window += 1;
        if in_window > limits.max_messages_per_sec {
            if !told_rate {
                told_rate = true;
                let msg = format!(
                    "more than {} messages in a second: the rest of this second's are dropped",
                    limits.max_messages_per_sec
                );
                reject(&out_tx, session, &counters, None, &msg).await;
            }
            continue;
        }
        let parsed = protocol::parse(text.as_str(), &limits);
        match parsed {
            Err(e) => reject(&out_tx, session, &counters, None, &e.to_string()).await,
            Ok(ClientMsg::Hello) => {
                let _ = out_tx
                    .send(Message::Text(state.info_json.clone().into()))
                    .await;
            }
            Ok(ClientMsg::Render(r)) => match r.validate(&limits, &state.config.extra_presets) {
                Err(e) => reject(&out_tx, session, &counters, Some(r.id), &e.to_string()).await,
                Ok(req) => {
                    let p = Arc::new(Pending {
                        req,
                        arrived: Instant::now(),
                    });
                    match p.req.purpose {
                        Purpose::View => {
                            counters.view_requests.fetch_add(1, Ordering::Relaxed);
                            let _ = req_tx.send(Some(p));
                        }
                        Purpose::Save => {
                            let id = p.req.id;
                            if save_tx.try_send(p).is_err() {
                                let msg = "two saves are already waiting; try again";
                                reject(&out_tx, session, &counters, Some(id), msg).await;
                            }
                        }
                    }
                }
            },
        }
    }
    drop(req_tx);
    drop(save_tx);
    drop(out_tx);
    let _ = worker.await;
    let _ = writer.await;
    log(&format!(
        "session {session} closed: {} messages, {} frames, {} requests superseded, {} renders cancelled, {} refused ({} still open)",
        counters.messages.load(Ordering::Relaxed),
        counters.frames.load(Ordering::Relaxed),
        counters.superseded(),
        counters.cancelled.load(Ordering::Relaxed),
        counters.errors.load(Ordering::Relaxed),
        state.active_sessions() - 1
    ));
}

/// Answers a refused message with an error (waiting for room in the outgoing queue, so
/// a client that floods without reading only slows itself down) and logs it.
async fn reject(
    out: &mpsc::Sender<Message>,
    session: u64,
    counters: &Counters,
    id: Option<u64>,
    msg: &str,
) {
    let n = counters.errors.fetch_add(1, Ordering::Relaxed) + 1;
    if n <= MAX_LOGGED_ERRORS {
        log(&format!("session {session}: refused a message: {msg}"));
    }
    let _ = out.send(error_text(id, msg)).await;
}

/// A relative crop box ([0, 1] of the volume's box per axis) in voxel index units: the box
/// spans [-0.5, n - 0.5] (cell convention).
pub(crate) fn crop_to_index(crop: [[f64; 2]; 3], dims: [usize; 3]) -> [[f64; 2]; 3] {
    let mut out = [[0.0; 2]; 3];
    for axis in 0..3 {
        let n = dims[axis] as f64;
        out[axis] = [-0.5 + crop[axis][0] * n, -0.5 + crop[axis][1] * n];
    }
    out
}

enum Job {
    View,
    Save(Arc<Pending>),
}

async fn worker(
    state: Arc<ServerState>,
    mut req_rx: watch::Receiver<Option<Arc<Pending>>>,
    mut save_rx: mpsc::Receiver<Arc<Pending>>,
    out: mpsc::Sender<Message>,
    counters: Arc<Counters>,
) {
    let mut planner = Planner::new();
    let mut changed = false;
    let idle = Duration::from_millis(state.config.idle_ms);
    let max_step = state.config.limits.max_step;
    loop {
        let job = if changed {
            changed = false;
            Job::View
        } else {
            tokio::select! {
                biased;
                s = save_rx.recv() => match s {
                    Some(p) => Job::Save(p),
                    None => break,
                },
                r = req_rx.changed() => match r {
                    Ok(()) => Job::View,
                    Err(_) => break,
                },
            }
        };
        let p = match job {
            Job::Save(p) => {
                let (w, h, step) = (p.req.width, p.req.height, p.req.step);
                if !frame(
                    &state,
                    &p,
                    w,
                    h,
                    step,
                    Quality::Save,
                    None,
                    &out,
                    &counters,
                    &mut planner,
                )
                .await
                {
                    break;
                }
                continue;
            }
            Job::View => match req_rx.borrow_and_update().clone() {
                Some(p) => p,
                None => continue,
            },
        };
        counters.taken.fetch_add(1, Ordering::Relaxed);
        let r = &p.req;
        // Tabs that render at the same time take turns on one renderer: each gets its
        // share of the budget, so every tab's previews keep to it.
        let sharing = state.rendering.load(Ordering::SeqCst) + 1;
        let budget = r.budget_ms.unwrap_or(state.config.budget_ms) / sharing as f64;
        if let Some(pv) = planner.preview(r.width, r.height, r.step, max_step, budget) {
            if !frame(
                &state,
                &p,
                pv.width,
                pv.height,
                pv.step,
                Quality::Preview,
                Some(req_rx.clone()),
                &out,
                &counters,
                &mut planner,
            )
            .await
            {
                break;
            }
            match req_rx.has_changed() {
                Err(_) => break,
                Ok(true) => {
                    changed = true;
                    continue;
                }
                Ok(false) => {}
            }
            if r.interactive {
                // Wait for the user to pause before spending time on the full frame.
                tokio::select! {
                    c = req_rx.changed() => {
                        if c.is_err() {
                            break;
                        }
                        changed = true;
                        continue;
                    }
                    _ = tokio::time::sleep(idle) => {}
                }
            }
        }
        if !frame(
            &state,
            &p,
            r.width,
            r.height,
            r.step,
            Quality::Full,
            Some(req_rx.clone()),
            &out,
            &counters,
            &mut planner,
        )
        .await
        {
            break;
        }
    }
}

/// Renders, encodes and sends one frame; false when the connection is gone. With
/// `newer`, the render stops (and nothing is sent) once that slot gets a newer request.
#[allow(clippy::too_many_arguments)]
async fn frame(
    state: &Arc<ServerState>,
    p: &Arc<Pending>,
    width: u32,
    height: u32,
    step: f64,
    quality: Quality,
    newer: Option<watch::Receiver<Option<Arc<Pending>>>>,
    out: &mpsc::Sender<Message>,
    counters: &Counters,
    planner: &mut Planner,
) -> bool {
    let cancel = Arc::new(AtomicBool::new(false));
    // Sets the flag when a newer request arrives (also while waiting for the renderer).
    let watcher = newer.map(|mut rx| {
        let cancel = cancel.clone();
        tokio::spawn(async move {
            if rx.changed().await.is_ok() {
                cancel.store(true, Ordering::Relaxed);
            }
        })
    });
    state.rendering.fetch_add(1, Ordering::SeqCst);
    let guard = state.renderer.clone().lock_owned().await;
    let volume = state.config.volume.clone();
    let mut options = state.config.options.clone();
    if let Some(e) = p.req.engine {
        options.engine = e;
    }
    let job = p.clone();
    let flag = cancel.clone();
    let result = tokio::task::spawn_blocking(move || {
        let mut renderer = guard;
        let r = &job.req;
        let camera = Camera::orbit(&volume, &r.orbit, width, height)
            .map_err(|e| ServerError::BadRequest(e.to_string()))?;
        let mut scene = Scene::new(volume, r.tf.clone());
        scene.mode = r.mode;
        scene.step_voxels = step;
        scene.lighting = r.shading.then(Lighting::default);
        if let Some(c) = r.crop {
            scene.clip.crop = Some(crop_to_index(c, scene.volume.dims()));
        }
        let t = Instant::now();
        renderer.set_cancel(Some(flag));
        let rendered = renderer.render(&scene, &camera, &options);
        renderer.set_cancel(None);
        let (frame, stats) = rendered.map_err(|e| match e {
            volcast::VolcastError::Cancelled => ServerError::Cancelled,
            e => ServerError::Render(e.to_string()),
        })?;
        let render_ms = t.elapsed().as_secs_f64() * 1e3;
        drop(renderer);
        let t = Instant::now();
        let rgba = frame.to_rgba8(Some(r.background));
        let (format, bytes) = encode::encode(&rgba, width, height, quality, r.format)?;
        let encode_ms = t.elapsed().as_secs_f64() * 1e3;
        Ok::<_, ServerError>((format, bytes, render_ms, encode_ms, stats))
    })
    .await;
    state.rendering.fetch_sub(1, Ordering::SeqCst);
    if let Some(w) = watcher {
        w.abort();
    }
    let result = match result {
        Ok(r) => r,
        Err(e) => Err(ServerError::Render(format!("the render task failed: {e}"))),
    };
    match result {
        Err(ServerError::Cancelled) => {
            // The newer request is waiting in the slot; the worker takes it next.
            counters.cancelled.fetch_add(1, Ordering::Relaxed);
            true
        }
        Err(e) => {
            counters.errors.fetch_add(1, Ordering::Relaxed);
            log(&format!("request {}: {e}", p.req.id));
            out.send(error_text(Some(p.req.id), &e.to_string()))
                .await
                .is_ok()
        }
        Ok((format, bytes, render_ms, encode_ms, stats)) => {
            planner.observe(width, height, step, render_ms);
            let header = FrameHeader {
                kind: "frame".into(),
                id: p.req.id,
                quality,
                width,
                height,
                request_width: p.req.width,
                request_height: p.req.height,
                format: format.into(),
                step,
                render_ms,
                encode_ms,
                latency_ms: p.arrived.elapsed().as_secs_f64() * 1e3,
                superseded: counters.superseded(),
                cancelled: counters.cancelled.load(Ordering::Relaxed),
                stats: serde_json::to_value(&stats).unwrap_or_default(),
            };
            counters.frames.fetch_add(1, Ordering::Relaxed);
            let msg = protocol::join_frame(&header, &bytes);
            out.send(Message::Binary(msg.into())).await.is_ok()
        }
    }
}
