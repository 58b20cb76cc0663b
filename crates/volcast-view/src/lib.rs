//! `volcast view`: an interactive viewer in the browser.
//!
//! An axum server serves one static page (embedded in the binary) and a WebSocket. The
//! page sends complete render requests (camera and settings); the server renders them
//! with the core [`volcast::Renderer`] and streams frames back. A newer request replaces
//! an older one that has not been rendered yet, so frames never queue up while the user
//! drags. While the user interacts the server renders previews at reduced resolution (and,
//! if that is not enough, a larger step) so that a frame fits the time budget; once input
//! pauses it renders the full-quality frame.
//!
//! The server serves only its page and the loaded volume: no file-system access.

pub mod encode;
pub mod info;
pub mod planner;
pub mod protocol;
mod session;

use std::future::Future;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;

use axum::extract::ws::WebSocketUpgrade;
use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use volcast::{RenderOptions, Renderer, Volume};

pub use protocol::Limits;

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error("{0}")]
    BadRequest(String),
    #[error("render failed: {0}")]
    Render(String),
    /// A newer request arrived while rendering: the frame is not sent.
    #[error("render cancelled by a newer request")]
    Cancelled,
    #[error("encoding the frame failed: {0}")]
    Encode(String),
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("server error: {0}")]
    Io(#[from] std::io::Error),
}

/// Everything `volcast view` needs to know.
#[derive(Clone)]
pub struct ViewConfig {
    pub volume: Arc<Volume>,
    /// What the page shows as the volume's name (the file name or `builtin:...`).
    pub name: String,
    pub host: IpAddr,
    /// 0 picks a free port.
    pub port: u16,
    /// Frame-time budget of previews while interacting, in milliseconds.
    pub budget_ms: f64,
    /// After an interactive request, wait this long for another one before rendering the
    /// full-quality frame.
    pub idle_ms: u64,
    /// Engine options; the page may choose another engine per request.
    pub options: RenderOptions,
    /// Preset the page starts with.
    pub default_preset: String,
    /// Transfer functions the page offers before the built-in presets, by name (such as
    /// one read from `--tf FILE`); a name shadows a built-in preset of the same name.
    pub extra_presets: Vec<volcast::TransferFunction>,
    pub limits: Limits,
    /// Most WebSocket connections at once; more are refused with 503.
    pub max_sessions: usize,
}

impl ViewConfig {
    /// Defaults: loopback, a free port, a 50 ms budget.
    pub fn new(volume: Arc<Volume>, name: &str) -> ViewConfig {
        let default_preset = if name.starts_with("builtin:shepp-logan") {
            "shepp-logan"
        } else {
            "grayscale"
        };
        ViewConfig {
            volume,
            name: name.to_string(),
            host: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: 0,
            budget_ms: 50.0,
            idle_ms: 150,
            options: RenderOptions::default(),
            default_preset: default_preset.to_string(),
            extra_presets: Vec::new(),
            limits: Limits::default(),
            max_sessions: 32,
        }
    }
}

/// Shared by every connection.
pub struct ServerState {
    pub config: ViewConfig,
    /// The `info` message, computed once (it includes the histogram).
    info_json: String,
    /// One renderer for all tabs: renders take turns (fairly, in arrival order) and
    /// each uses every core; acceleration structures are kept between frames.
    renderer: Arc<tokio::sync::Mutex<Renderer>>,
    active: AtomicUsize,
    opened: AtomicU64,
    /// Connections whose worker is rendering or waiting for the renderer now.
    rendering: AtomicUsize,
}

impl ServerState {
    /// WebSocket connections open now.
    pub fn active_sessions(&self) -> usize {
        self.active.load(Ordering::SeqCst)
    }
    /// WebSocket connections opened since the start.
    pub fn sessions_opened(&self) -> u64 {
        self.opened.load(Ordering::SeqCst)
    }
    /// Connections whose worker is rendering (or waiting for the renderer) now.
    pub fn renders_in_progress(&self) -> usize {
        self.rendering.load(Ordering::SeqCst)
    }
}

/// Writes a log line to standard error.
pub(crate) fn log(msg: &str) {
    eprintln!("volcast view: {msg}");
}

const INDEX_HTML: &str = include_str!("../assets/index.html");
const VIEWER_JS: &str = include_str!("../assets/viewer.js");
const VIEWER_CSS: &str = include_str!("../assets/viewer.css");

fn asset(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

async fn ws_handler(State(state): State<Arc<ServerState>>, ws: WebSocketUpgrade) -> Response {
    if state.active.load(Ordering::SeqCst) >= state.config.max_sessions {
        log("refused a connection: too many open sessions");
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            "too many viewer connections are open",
        )
            .into_response();
    }
    // The transport limit is generous; the protocol's own, smaller limit answers with an
    // error message instead of closing the socket.
    let transport_limit = state.config.limits.max_message_bytes * 16;
    ws.max_message_size(transport_limit)
        .max_frame_size(transport_limit)
        .on_upgrade(move |socket| session::run(socket, state))
}

/// The router: the page, its script and style, and the WebSocket; nothing else.
pub fn router(state: Arc<ServerState>) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { asset("text/html; charset=utf-8", INDEX_HTML) }),
        )
        .route(
            "/viewer.js",
            get(|| async { asset("text/javascript; charset=utf-8", VIEWER_JS) }),
        )
        .route(
            "/viewer.css",
            get(|| async { asset("text/css; charset=utf-8", VIEWER_CSS) }),
        )
        .route("/ws", get(ws_handler))
        .with_state(state)
}

/// A bound, not yet running server.
pub struct Server {
    listener: tokio::net::TcpListener,
    state: Arc<ServerState>,
}

impl Server {
    /// Prepares the state (histogram, engine probe) and binds the address.
    pub async fn bind(config: ViewConfig) -> Result<Server, ServerError> {
        let addr = SocketAddr::new(config.host, config.port);
        let mut renderer = Renderer::new();
        let info_json = info::info_json(&config, &mut renderer);
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(|source| ServerError::Bind { addr, source })?;
        let state = Arc::new(ServerState {
            config,
            info_json,
            renderer: Arc::new(tokio::sync::Mutex::new(renderer)),
            active: AtomicUsize::new(0),
            opened: AtomicU64::new(0),
            rendering: AtomicUsize::new(0),
        });
        Ok(Server { listener, state })
    }

    pub fn local_addr(&self) -> Result<SocketAddr, ServerError> {
        Ok(self.listener.local_addr()?)
    }

    pub fn state(&self) -> Arc<ServerState> {
        self.state.clone()
    }

    /// Serves until `shutdown` completes.
    pub async fn run_until(
        self,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> Result<(), ServerError> {
        axum::serve(self.listener, router(self.state))
            .with_graceful_shutdown(shutdown)
            .await?;
        Ok(())
    }

    /// Serves forever.
    pub async fn run(self) -> Result<(), ServerError> {
        self.run_until(std::future::pending()).await
    }
}

/// True for addresses only this machine can reach.
pub fn is_loopback(host: IpAddr) -> bool {
    host.is_loopback()
}

/// Runs the viewer until the process is stopped: binds, calls `on_ready` with the
/// address, then serves. Blocks the calling thread.
pub fn serve(config: ViewConfig, on_ready: impl FnOnce(SocketAddr)) -> Result<(), ServerError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        if !is_loopback(config.host) {
            log(&format!(
                "warning: listening on {}, which other machines may reach; the viewer has no \
                 authentication",
                config.host
            ));
        }
        let server = Server::bind(config).await?;
        on_ready(server.local_addr()?);
        server
            .run_until(async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await
    })
}
