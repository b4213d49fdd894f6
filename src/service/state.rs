//! The shared state of the handlers, [`AppState`]: every component is a documented field.

use super::auth::ApiKeys;
use super::callback::Callbacks;
use super::config::Config;
use super::queue::{JobQueue, RunOutcome, Runner};
use super::store::{JobStore, SqliteStore};
use anyhow::Context;
use bytes::Bytes;
use metrics_exporter_prometheus::PrometheusHandle;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// What every handler can reach.
#[derive(Clone)]
pub struct AppState {
    /// Durable job records and files.
    pub store: Arc<dyn JobStore>,
    /// The bounded queue of waiting jobs and the registry of running ones.
    pub queue: Arc<JobQueue>,
    /// Runs jobs (the worker threads share it; tests drain the queue with it).
    pub runner: Runner,
    /// The checked configuration.
    pub config: Arc<Config>,
    /// API keys (empty: no authentication).
    pub keys: Arc<ApiKeys>,
    /// The Prometheus recorder's handle.
    pub metrics: PrometheusHandle,
    /// The OpenAPI document, rendered once.
    pub openapi_json: Bytes,
    /// Set when shutdown starts: `/readyz` answers 503, new jobs are refused.
    pub shutting_down: Arc<AtomicBool>,
}

impl AppState {
    /// Opens the store in the configured data folder, recovers interrupted jobs and queues
    /// everything waiting; starts no worker (see [`super::Server`]). Must be called inside a
    /// tokio runtime.
    pub async fn open(config: Config) -> anyhow::Result<AppState> {
        let data_dir = config.data_dir.clone();
        let store = tokio::task::spawn_blocking(move || SqliteStore::open(&data_dir))
            .await?
            .with_context(|| format!("{}: cannot open the job store", config.data_dir.display()))?;
        Self::with_store(config, Arc::new(store)).await
    }

    /// Like [`AppState::open`] with another store.
    pub async fn with_store(config: Config, store: Arc<dyn JobStore>) -> anyhow::Result<AppState> {
        let recovery = store
            .recover(config.max_attempts)
            .await
            .context("cannot recover the jobs of the previous run")?;
        if recovery.requeued + recovery.failed + recovery.canceled > 0
            || !recovery.queued.is_empty()
        {
            tracing::info!(
                queued = recovery.queued.len(),
                requeued = recovery.requeued,
                failed = recovery.failed,
                canceled = recovery.canceled,
                "recovered jobs from the previous run"
            );
        }
        let queue = JobQueue::new(config.queue_capacity);
        for id in recovery.queued {
            queue.push(id);
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(config.threads)
            .thread_name(|i| format!("tubehex-mesh-{i}"))
            .build()
            .context("cannot start the meshing thread pool")?;
        let callbacks = Callbacks::new(config.callbacks.clone())
            .context("cannot build the HTTP client for callbacks")?;
        // Callbacks a crash interrupted: sent again (receivers dedupe by `webhook-id`).
        let pending = store
            .pending_callbacks()
            .await
            .context("cannot list the pending callbacks")?;
        if !pending.is_empty() {
            tracing::info!(count = pending.len(), "resending interrupted callbacks");
        }
        for job in &pending {
            if let Some(url) = &job.callback_url {
                callbacks.deliver(
                    &tokio::runtime::Handle::current(),
                    url.clone(),
                    job,
                    store.clone(),
                );
            }
        }
        let config = Arc::new(config);
        let runner = Runner::new(
            store.clone(),
            queue.clone(),
            Arc::new(pool),
            tokio::runtime::Handle::current(),
            config.clone(),
            callbacks,
        );
        let metrics = super::metrics::handle();
        metrics::gauge!("tubehex_queue_capacity").set(config.queue_capacity as f64);
        Ok(AppState {
            store,
            queue,
            runner,
            keys: Arc::new(ApiKeys::new(&config.api_keys)),
            config,
            metrics,
            openapi_json: Bytes::from(super::openapi::spec_json()),
            shutting_down: Arc::new(AtomicBool::new(false)),
        })
    }

    /// Runs queued jobs on a blocking thread until the queue is empty; returns how many ran.
    pub async fn run_pending_jobs(&self) -> usize {
        let runner = self.runner.clone();
        tokio::task::spawn_blocking(move || {
            let mut n = 0;
            while let RunOutcome::Ran(_) = runner.run_next() {
                n += 1;
            }
            n
        })
        .await
        .unwrap_or(0)
    }

    /// Whether shutdown has started.
    pub fn is_shutting_down(&self) -> bool {
        self.shutting_down.load(Ordering::SeqCst)
    }
}
