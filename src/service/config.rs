//! Configuration of the service in two steps: the raw command-line flags ([`ServeArgs`], each
//! also an environment variable) become a checked [`Config`], which the rest of the service
//! reads. Tests build a [`Config`] directly with [`Config::new`].

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// `tubehex serve` flags. Every flag can also be set by the environment variable named in its
/// help; the defaults work on a fresh machine.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "TUBEHEX_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Folder of the job database and files (created if missing).
    #[arg(long, env = "TUBEHEX_DATA_DIR", default_value = "./tubehex-data")]
    pub data_dir: PathBuf,
    /// Jobs meshed at the same time [default: the number of cores].
    #[arg(long, env = "TUBEHEX_WORKERS")]
    pub workers: Option<usize>,
    /// Threads of the meshing (rayon) pool [default: the number of cores].
    #[arg(long, env = "TUBEHEX_THREADS")]
    pub threads: Option<usize>,
    /// Jobs waiting at most; beyond, POST /v1/jobs answers 503 with Retry-After.
    #[arg(long, env = "TUBEHEX_QUEUE_CAPACITY", default_value_t = 1024)]
    pub queue_capacity: usize,
    /// File of API keys, one per line (`#` comments). When set (or TUBEHEX_API_KEYS is), every
    /// /v1 call needs `Authorization: Bearer <key>` and sees only its key's jobs.
    #[arg(long, env = "TUBEHEX_API_KEYS_FILE")]
    pub api_keys_file: Option<PathBuf>,
    /// API keys, comma-separated (in addition to --api-keys-file).
    #[arg(long, env = "TUBEHEX_API_KEYS", hide_env_values = true)]
    pub api_keys: Option<String>,
    /// Secret for the HMAC-SHA256 signature of completion callbacks.
    #[arg(long, env = "TUBEHEX_CALLBACK_SECRET", hide_env_values = true)]
    pub callback_secret: Option<String>,
    /// Let completion callbacks go to loopback, private, link-local and other internal
    /// addresses (refused by default: a job's callback_url must not reach the service's own
    /// network).
    #[arg(long, env = "TUBEHEX_ALLOW_PRIVATE_CALLBACKS")]
    pub allow_private_callbacks: bool,
    /// Log format on stderr.
    #[arg(long, env = "TUBEHEX_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// Time limit of one job, in seconds.
    #[arg(long, env = "TUBEHEX_JOB_TIMEOUT", default_value_t = 600)]
    pub job_timeout_secs: u64,
    /// Time limit of one HTTP request, in seconds.
    #[arg(long, env = "TUBEHEX_REQUEST_TIMEOUT", default_value_t = 60)]
    pub request_timeout_secs: u64,
    /// Largest request body (skeleton and surface uploads), in bytes.
    #[arg(long, env = "TUBEHEX_MAX_BODY_BYTES", default_value_t = 32 << 20)]
    pub max_body_bytes: usize,
    /// Most skeleton vertices, as read and after resampling (estimated before running).
    #[arg(long, env = "TUBEHEX_MAX_VERTICES", default_value_t = 100_000)]
    pub max_vertices: usize,
    /// Most triangles of an uploaded surface.
    #[arg(
        long,
        env = "TUBEHEX_MAX_SURFACE_TRIANGLES",
        default_value_t = 2_000_000
    )]
    pub max_surface_triangles: u64,
    /// Most hexes of a result mesh.
    #[arg(long, env = "TUBEHEX_MAX_HEXES", default_value_t = 2_000_000)]
    pub max_hexes: usize,
    /// Most bytes of all mesh files of one result together.
    #[arg(long, env = "TUBEHEX_MAX_RESULT_BYTES", default_value_t = 2 << 30)]
    pub max_result_bytes: u64,
    /// Runs of one job at most (a run interrupted by a crash counts).
    #[arg(long, env = "TUBEHEX_MAX_ATTEMPTS", default_value_t = 3)]
    pub max_attempts: u32,
    /// On SIGTERM, how long running jobs may go on before they are re-queued, in seconds.
    #[arg(long, env = "TUBEHEX_SHUTDOWN_GRACE", default_value_t = 20)]
    pub shutdown_grace_secs: u64,
}

/// Log line format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// Limits on inputs and results.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct Limits {
    /// Largest request body. Default value: 32 MiB.
    pub max_body_bytes: usize,
    /// Most skeleton vertices (read, and estimated after resampling). Default value: 100 000.
    pub max_vertices: usize,
    /// Most surface triangles. Default value: 2 000 000.
    pub max_surface_triangles: u64,
    /// Most hexes in a result. Default value: 2 000 000.
    pub max_hexes: usize,
    /// Most bytes of a result's files together. Default value: 2 GiB.
    pub max_result_bytes: u64,
    /// Time limit of a job. Default value: 600 s.
    pub job_timeout: Duration,
    /// Time limit of an HTTP request. Default value: 60 s.
    pub request_timeout: Duration,
}

/// Completion callback delivery.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct CallbackConfig {
    /// HMAC-SHA256 secret; without one, callbacks are sent unsigned.
    pub secret: Option<String>,
    /// Deliveries tried at most. Default value: 5.
    pub attempts: u32,
    /// Delay before the first retry, doubled each time. Default value: 1 s.
    pub first_backoff: Duration,
    /// Time limit of one delivery. Default value: 10 s.
    pub timeout: Duration,
    /// Allow callbacks to internal addresses (see [`super::callback::is_internal`]). Default
    /// value: false.
    pub allow_private: bool,
}

/// The checked configuration of a service instance.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct Config {
    /// Listen address. Default value: 127.0.0.1:8080.
    pub addr: SocketAddr,
    /// Data folder. Default value: `./tubehex-data`.
    pub data_dir: PathBuf,
    /// Concurrent jobs. Default value: the number of cores.
    pub workers: usize,
    /// Threads of the meshing pool. Default value: the number of cores.
    pub threads: usize,
    /// Waiting jobs at most. Default value: 1024.
    pub queue_capacity: usize,
    /// API keys; empty means no authentication.
    pub api_keys: Vec<String>,
    /// Callbacks.
    pub callbacks: CallbackConfig,
    /// Limits.
    pub limits: Limits,
    /// Runs of a job at most. Default value: 3.
    pub max_attempts: u32,
    /// Grace period for running jobs at shutdown. Default value: 20 s.
    pub shutdown_grace: Duration,
    /// Log format. Default value: text.
    pub log_format: LogFormat,
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl Config {
    /// The defaults, with this data folder.
    pub fn new(data_dir: impl Into<PathBuf>) -> Config {
        Config {
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            data_dir: data_dir.into(),
            workers: cores(),
            threads: cores(),
            queue_capacity: 1024,
            api_keys: Vec::new(),
            callbacks: CallbackConfig {
                secret: None,
                attempts: 5,
                first_backoff: Duration::from_secs(1),
                timeout: Duration::from_secs(10),
                allow_private: false,
            },
            limits: Limits {
                max_body_bytes: 32 << 20,
                max_vertices: 100_000,
                max_surface_triangles: 2_000_000,
                max_hexes: 2_000_000,
                max_result_bytes: 2 << 30,
                job_timeout: Duration::from_secs(600),
                request_timeout: Duration::from_secs(60),
            },
            max_attempts: 3,
            shutdown_grace: Duration::from_secs(20),
            log_format: LogFormat::Text,
        }
    }

    /// Checks the flags and reads the API keys file.
    pub fn from_args(args: &ServeArgs) -> anyhow::Result<Config> {
        use anyhow::{Context, ensure};
        let mut c = Config::new(&args.data_dir);
        c.addr = args.addr;
        if let Some(w) = args.workers {
            ensure!(w >= 1, "--workers must be at least 1");
            c.workers = w;
        }
        if let Some(t) = args.threads {
            ensure!(t >= 1, "--threads must be at least 1");
            c.threads = t;
        }
        ensure!(
            args.queue_capacity >= 1,
            "--queue-capacity must be at least 1"
        );
        c.queue_capacity = args.queue_capacity;
        if let Some(path) = &args.api_keys_file {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("{}: cannot read the API keys file", path.display()))?;
            c.api_keys.extend(parse_keys(&text));
            ensure!(
                !c.api_keys.is_empty(),
                "{}: the API keys file has no key",
                path.display()
            );
        }
        if let Some(list) = &args.api_keys {
            c.api_keys.extend(
                list.split(',')
                    .map(str::trim)
                    .filter(|k| !k.is_empty())
                    .map(String::from),
            );
        }
        c.callbacks.secret = args.callback_secret.clone().filter(|s| !s.is_empty());
        c.callbacks.allow_private = args.allow_private_callbacks;
        c.log_format = args.log_format;
        ensure!(
            args.job_timeout_secs >= 1,
            "--job-timeout-secs must be at least 1"
        );
        c.limits.job_timeout = Duration::from_secs(args.job_timeout_secs);
        ensure!(
            args.request_timeout_secs >= 1,
            "--request-timeout-secs must be at least 1"
        );
        c.limits.request_timeout = Duration::from_secs(args.request_timeout_secs);
        ensure!(
            args.max_body_bytes >= 1024,
            "--max-body-bytes must be at least 1024"
        );
        c.limits.max_body_bytes = args.max_body_bytes;
        c.limits.max_vertices = args.max_vertices;
        c.limits.max_surface_triangles = args.max_surface_triangles;
        c.limits.max_hexes = args.max_hexes;
        c.limits.max_result_bytes = args.max_result_bytes;
        ensure!(args.max_attempts >= 1, "--max-attempts must be at least 1");
        c.max_attempts = args.max_attempts;
        c.shutdown_grace = Duration::from_secs(args.shutdown_grace_secs);
        Ok(c)
    }
}

/// API keys of a keys file: one per line, blank lines and `#` comments ignored.
pub fn parse_keys(text: &str) -> Vec<String> {
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(String::from)
        .collect()
}
