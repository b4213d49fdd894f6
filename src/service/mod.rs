//! The HTTP service: meshing jobs over a REST API (`tubehex serve`).
//!
//! A thin layer over the library: it knows nothing of geometry, and the mesher knows nothing of
//! HTTP. Jobs are accepted into a bounded queue, stored durably (SQLite in WAL mode plus files
//! in the data folder), run by worker threads on a rayon pool, and read back through the API.
//!
//! ```text
//! request ─▶ middleware (request id, trace, gzip, problem+json, timeout, catch-panic, body limit)
//!         ─▶ routes/ (jobs, meshes, health) ─▶ AppState { store, queue, config, keys, metrics }
//! queue ─▶ Workers (OS threads) ─▶ Runner ─▶ rayon pool: pipeline::mesh_skeleton / mesh_surface
//!       ─▶ io writers
//!       ─▶ store (record + files) ─▶ callback (signed POST, retried)
//! ```
//!
//! | module | owns |
//! |---|---|
//! | [`config`] | flags and env vars → checked [`Config`] |
//! | [`job`] | ids, states, records, the JSON documents |
//! | [`store`] | the [`store::JobStore`] trait and its SQLite + files implementation |
//! | [`queue`] | the bounded queue, workers, the job runner, cancellation |
//! | [`routes`] | handlers and their OpenAPI declarations |
//! | [`error`] | [`error::ApiError`] → RFC 9457 problem documents, in one place |
//! | [`auth`], [`callback`], [`metrics`], [`openapi`], [`surface`] | what their names say |
//!
//! Dependencies run `service → pipeline, skeleton, surface, io, quality`, never back.

pub mod auth;
pub mod callback;
pub mod config;
pub mod error;
pub mod job;
pub mod metrics;
pub mod openapi;
pub mod queue;
pub mod routes;
pub mod state;
pub mod store;
pub mod surface;

pub use config::{Config, LogFormat, ServeArgs};
pub use state::AppState;

use anyhow::Context;
use axum::Router;
use axum::extract::{DefaultBodyLimit, Request};
use axum::http::StatusCode;
use queue::{StopReason, Workers};
use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::time::Instant;
use tower::ServiceBuilder;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::compression::CompressionLayer;
use tower_http::limit::RequestBodyLimitLayer;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::{DefaultOnResponse, TraceLayer};

/// The router with every route and middleware, over `state`. Tests drive it with `oneshot`;
/// [`Server`] serves it on a socket.
pub fn app(state: AppState) -> Router {
    let limits = state.config.limits.clone();
    let (router, _spec) = routes::api_router().split_for_parts();
    router
        .route_layer(axum::middleware::from_fn(metrics::track_http))
        .fallback(|| async {
            error::problem(
                StatusCode::NOT_FOUND,
                "no-route",
                "no such resource".into(),
                None,
            )
        })
        .with_state(state)
        .layer(
            ServiceBuilder::new()
                .layer(SetRequestIdLayer::x_request_id(MakeRequestUuid))
                .layer(
                    TraceLayer::new_for_http()
                        .make_span_with(|req: &Request| {
                            let id = req
                                .headers()
                                .get("x-request-id")
                                .and_then(|v| v.to_str().ok())
                                .unwrap_or("");
                            tracing::info_span!(
                                "request",
                                method = %req.method(),
                                uri = %req.uri(),
                                request_id = %id
                            )
                        })
                        .on_response(DefaultOnResponse::new().level(tracing::Level::INFO)),
                )
                .layer(PropagateRequestIdLayer::x_request_id())
                .layer(axum::middleware::map_response(weaken_etag_when_encoded))
                .layer(CompressionLayer::new())
                .layer(axum::middleware::from_fn(error::problem_layer))
                .layer(TimeoutLayer::with_status_code(
                    StatusCode::REQUEST_TIMEOUT,
                    limits.request_timeout,
                ))
                .layer(CatchPanicLayer::new())
                .layer(RequestBodyLimitLayer::new(limits.max_body_bytes))
                .layer(DefaultBodyLimit::disable()),
        )
}

/// A strong `ETag` names exact bytes; once the compression layer has gzipped a response it
/// only holds for the decoded content, so it becomes weak (`W/"…"`), which `If-None-Match`
/// still matches.
async fn weaken_etag_when_encoded<B>(mut resp: axum::http::Response<B>) -> axum::http::Response<B> {
    use axum::http::{HeaderValue, header};
    if resp.headers().contains_key(header::CONTENT_ENCODING)
        && let Some(tag) = resp
            .headers()
            .get(header::ETAG)
            .and_then(|v| v.to_str().ok())
        && !tag.starts_with("W/")
        && let Ok(weak) = HeaderValue::from_str(&format!("W/{tag}"))
    {
        resp.headers_mut().insert(header::ETAG, weak);
    }
    resp
}

/// A running service: the HTTP server on its socket and the worker threads.
pub struct Server {
    addr: SocketAddr,
    state: AppState,
    stop_http: Option<tokio::sync::oneshot::Sender<()>>,
    http: tokio::task::JoinHandle<std::io::Result<()>>,
    workers: Option<Workers>,
}

impl Server {
    /// Opens the store of `config`, recovers, binds `config.addr` (port 0 picks a free one)
    /// and starts serving and working.
    pub async fn start(config: Config) -> anyhow::Result<Server> {
        let state = AppState::open(config).await?;
        Server::start_with_state(state).await
    }

    /// Starts serving an opened state.
    pub async fn start_with_state(state: AppState) -> anyhow::Result<Server> {
        let listener = tokio::net::TcpListener::bind(state.config.addr)
            .await
            .with_context(|| format!("cannot listen on {}", state.config.addr))?;
        let addr = listener.local_addr()?;
        let workers =
            Workers::start(&state.runner, state.config.workers).context("cannot start workers")?;
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let router = app(state.clone());
        let http = tokio::spawn(async move {
            axum::serve(listener, router)
                .with_graceful_shutdown(async move {
                    let _ = rx.await;
                })
                .await
        });
        tracing::info!(
            %addr,
            data_dir = %state.config.data_dir.display(),
            workers = state.config.workers,
            threads = state.config.threads,
            api_keys = state.keys.enabled(),
            "tubehex listening"
        );
        Ok(Server {
            addr,
            state,
            stop_http: Some(tx),
            http,
            workers: Some(workers),
        })
    }

    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The shared state.
    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// Graceful shutdown: refuse new jobs, finish the HTTP requests in flight, give running jobs
    /// the grace period, then re-queue those still running (they run again at the next start).
    pub async fn shutdown(mut self) -> anyhow::Result<()> {
        self.state.shutting_down.store(true, Ordering::SeqCst);
        self.state.queue.close();
        if let Some(tx) = self.stop_http.take() {
            let _ = tx.send(());
        }
        match tokio::time::timeout(self.state.config.limits.request_timeout, &mut self.http).await {
            Ok(Ok(Ok(()))) => {}
            Ok(Ok(Err(e))) => tracing::warn!(error = %e, "the HTTP server stopped with an error"),
            Ok(Err(e)) => tracing::warn!(error = %e, "the HTTP task failed"),
            Err(_) => {
                tracing::warn!("HTTP requests still open after the timeout; closing them");
                self.http.abort();
            }
        }
        let deadline = Instant::now() + self.state.config.shutdown_grace;
        while self.state.queue.running() > 0 && Instant::now() < deadline {
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        let running = self.state.queue.running();
        if running > 0 {
            tracing::info!(running, "re-queueing running jobs");
        }
        self.state.queue.stop_all(StopReason::Shutdown);
        if let Some(workers) = self.workers.take() {
            tokio::task::spawn_blocking(move || workers.join()).await?;
        }
        tracing::info!("tubehex stopped");
        Ok(())
    }
}

/// Sets up logging on stderr (`RUST_LOG` filters; default `info`).
pub fn init_logging(format: LogFormat) {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(filter);
    let _ = match format {
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
        LogFormat::Text => builder
            .with_ansi(std::io::stderr().is_terminal())
            .try_init(),
    };
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}

/// `tubehex serve`: runs the service until SIGTERM or Ctrl-C, then shuts down gracefully.
pub fn serve(args: ServeArgs) -> anyhow::Result<()> {
    let config = Config::from_args(&args)?;
    init_logging(config.log_format);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("tubehex-http")
        .build()
        .context("cannot start the async runtime")?;
    rt.block_on(async move {
        let server = Server::start(config).await?;
        shutdown_signal().await;
        tracing::info!("shutdown requested");
        server.shutdown().await
    })
}
