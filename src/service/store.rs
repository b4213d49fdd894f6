//! Durable job storage behind one trait, [`JobStore`]: job records and their files (inputs,
//! meshes). The embedded implementation, [`SqliteStore`], keeps records in SQLite (WAL,
//! `synchronous=FULL`) and files in the data folder, each written atomically (temp file, fsync,
//! rename, fsync of the folder). Claims and progress go through a second connection with
//! `synchronous=NORMAL`: losing one to a power cut only runs a job again. A Postgres +
//! object-storage backend can implement the same trait without touching the handlers.
//!
//! State changes are compare-and-set (`UPDATE … WHERE status = …`), so a cancel and a
//! finishing worker cannot both win.

use super::job::{JobFailure, JobId, JobRecord, JobResult, JobStatus, now_ms};
use bytes::Bytes;
use rusqlite::{Connection, OptionalExtension, Row, params};
use std::future::Future;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::{Arc, Mutex};

/// Why a store operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The database failed.
    #[error("database: {0}")]
    Database(#[from] rusqlite::Error),
    /// A file operation failed.
    #[error("{}: {source}", .path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A stored document does not read back.
    #[error("corrupt record {id}: {detail}")]
    Corrupt {
        /// The job.
        id: String,
        /// What is wrong.
        detail: String,
    },
    /// A listing cursor that this store did not produce.
    #[error("invalid cursor")]
    BadCursor,
    /// A blocking task was lost (the runtime is shutting down).
    #[error("store task failed: {0}")]
    Task(String),
}

/// The result of store operations.
pub type StoreResult<T> = Result<T, StoreError>;
/// The future a store operation returns.
pub type StoreFuture<'a, T> = Pin<Box<dyn Future<Output = StoreResult<T>> + Send + 'a>>;

/// A stored file opened for streaming.
pub struct FileStream {
    /// Its size in bytes.
    pub len: u64,
    /// Its content.
    pub reader: Pin<Box<dyn tokio::io::AsyncRead + Send>>,
}

/// The outcome of [`JobStore::insert`].
#[derive(Debug, Clone)]
pub enum Inserted {
    /// The job was stored.
    New(JobRecord),
    /// The owner already has a job with this idempotency key: that one, unchanged.
    Existing(JobRecord),
}

/// How a run ended, for [`JobStore::finish`].
#[derive(Debug, Clone)]
pub enum Finish {
    /// With a mesh.
    Succeeded(Box<JobResult>),
    /// Without one.
    Failed(JobFailure),
    /// Stopped on request.
    Canceled,
    /// Interrupted by a shutdown: back to `queued`, the attempt not counted.
    Requeue,
}

/// The outcome of [`JobStore::cancel`].
#[derive(Debug, Clone)]
pub enum CancelOutcome {
    /// It was queued and is now canceled.
    Canceled(JobRecord),
    /// It is running; the cancel is recorded and the worker will stop at its next check.
    Requested(JobRecord),
    /// It had already finished.
    Finished(JobRecord),
    /// No such job.
    NotFound,
}

/// A listing request.
#[derive(Debug, Clone)]
pub struct ListQuery {
    /// Only this owner's jobs.
    pub owner: String,
    /// Only jobs in this status.
    pub status: Option<JobStatus>,
    /// At most this many.
    pub limit: usize,
    /// Continue after this cursor (from a previous page).
    pub cursor: Option<String>,
}

/// A page of jobs, newest first.
#[derive(Debug, Clone)]
pub struct ListPage {
    /// The jobs.
    pub jobs: Vec<JobRecord>,
    /// The cursor of the next page, if there may be one.
    pub next_cursor: Option<String>,
}

/// What [`JobStore::recover`] did at startup.
#[derive(Debug, Clone, Default)]
pub struct Recovery {
    /// Jobs to run, oldest first: the queued ones and the re-queued interrupted ones.
    pub queued: Vec<JobId>,
    /// Interrupted jobs put back in the queue.
    pub requeued: usize,
    /// Interrupted jobs that had used all their attempts and were failed.
    pub failed: usize,
    /// Interrupted jobs whose cancel had been requested, now canceled.
    pub canceled: usize,
}

/// Durable storage of jobs and their files.
pub trait JobStore: Send + Sync + 'static {
    /// Stores a new job, unless the owner already has one with the same idempotency key.
    fn insert(&self, job: JobRecord) -> StoreFuture<'_, Inserted>;
    /// A job by id.
    fn get(&self, id: JobId) -> StoreFuture<'_, Option<JobRecord>>;
    /// The owner's job created with this idempotency key, if any.
    fn find_by_key(&self, owner: String, key: String) -> StoreFuture<'_, Option<JobRecord>>;
    /// A page of an owner's jobs, newest first.
    fn list(&self, query: ListQuery) -> StoreFuture<'_, ListPage>;
    /// Moves a queued job to running (one more attempt); `None` if it is not queued anymore.
    fn claim(&self, id: JobId) -> StoreFuture<'_, Option<JobRecord>>;
    /// Records the stage a running job is in.
    fn set_progress(&self, id: JobId, stage: String, progress: f64) -> StoreFuture<'_, ()>;
    /// Ends a running job; `None` if it is not running anymore (deleted meanwhile), or, for
    /// [`Finish::Succeeded`], if a cancel was requested meanwhile (the cancel wins).
    fn finish(&self, id: JobId, how: Finish) -> StoreFuture<'_, Option<JobRecord>>;
    /// Cancels a queued job or asks a running one to stop.
    fn cancel(&self, id: JobId) -> StoreFuture<'_, CancelOutcome>;
    /// Removes a job and its files; false if there was none.
    fn delete(&self, id: JobId) -> StoreFuture<'_, bool>;
    /// At startup: re-queues running jobs (failing those past `max_attempts`) and lists what
    /// is to run.
    fn recover(&self, max_attempts: u32) -> StoreFuture<'_, Recovery>;
    /// Number of jobs per status.
    fn counts(&self) -> StoreFuture<'_, Vec<(JobStatus, u64)>>;
    /// Stores a file of a job, atomically.
    fn put_file(&self, id: JobId, name: String, bytes: Bytes) -> StoreFuture<'_, ()>;
    /// A file of a job, if present, read whole (inputs).
    fn get_file(&self, id: JobId, name: String) -> StoreFuture<'_, Option<Bytes>>;
    /// A file of a job, if present, opened for streaming (downloads).
    fn open_file(&self, id: JobId, name: String) -> StoreFuture<'_, Option<FileStream>>;
    /// Removes one file of a job, if present.
    fn remove_file(&self, id: JobId, name: String) -> StoreFuture<'_, ()>;
    /// Checks that the store answers (readiness).
    fn check(&self) -> StoreFuture<'_, ()>;
    /// Marks a job's completion callback as done (delivered or given up).
    fn callback_done(&self, id: JobId) -> StoreFuture<'_, ()>;
    /// Finished jobs whose completion callback is still pending (a restart resends them).
    fn pending_callbacks(&self) -> StoreFuture<'_, Vec<JobRecord>>;
}

/// The embedded store: SQLite (WAL) for records, the data folder for files.
pub struct SqliteStore {
    /// `synchronous=FULL`: acceptance, results, cancels, deletions survive a power loss.
    conn: Arc<Mutex<Connection>>,
    /// `synchronous=NORMAL` (durable across a process crash, not a power loss): claims and
    /// progress, whose loss only means a job runs again or shows an older stage.
    fast: Arc<Mutex<Connection>>,
    files: Arc<FileArea>,
}

const MIGRATIONS: &[&str] = &[
    r#"
CREATE TABLE jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    owner TEXT NOT NULL,
    status TEXT NOT NULL,
    stage TEXT,
    progress REAL NOT NULL DEFAULT 0,
    attempts INTEGER NOT NULL DEFAULT 0,
    created_at INTEGER NOT NULL,
    started_at INTEGER,
    finished_at INTEGER,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    idempotency_key TEXT,
    request_hash TEXT NOT NULL,
    callback_url TEXT,
    options TEXT NOT NULL,
    input TEXT NOT NULL,
    warnings TEXT NOT NULL,
    error TEXT,
    result TEXT
);
CREATE UNIQUE INDEX jobs_idempotency ON jobs(owner, idempotency_key)
    WHERE idempotency_key IS NOT NULL;
CREATE INDEX jobs_owner_seq ON jobs(owner, seq);
CREATE INDEX jobs_status_seq ON jobs(status, seq);
"#,
    // 2: a finished job's callback stays pending until delivered or given up, so that a
    // restart sends the ones a crash interrupted.
    r#"
ALTER TABLE jobs ADD COLUMN callback_pending INTEGER NOT NULL DEFAULT 0;
"#,
];

const COLUMNS: &str = "id, owner, status, stage, progress, attempts, created_at, started_at, \
    finished_at, cancel_requested, idempotency_key, request_hash, callback_url, options, input, \
    warnings, error, result, seq";

impl SqliteStore {
    /// Opens (creating if needed) the store in `data_dir`: `tubehex.sqlite3` and `jobs/`.
    pub fn open(data_dir: &Path) -> StoreResult<SqliteStore> {
        let file_err = |path: &Path| {
            let path = path.to_path_buf();
            move |source| StoreError::File { path, source }
        };
        std::fs::create_dir_all(data_dir).map_err(file_err(data_dir))?;
        let jobs_dir = data_dir.join("jobs");
        std::fs::create_dir_all(&jobs_dir).map_err(file_err(&jobs_dir))?;
        let conn = Connection::open(data_dir.join("tubehex.sqlite3"))?;
        conn.busy_timeout(std::time::Duration::from_secs(10))?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "FULL")?;
        conn.pragma_update(None, "foreign_keys", "ON")?;
        let version: i64 = conn.pragma_query_value(None, "user_version", |r| r.get(0))?;
        for (i, sql) in MIGRATIONS.iter().enumerate().skip(version.max(0) as usize) {
            let tx = conn.unchecked_transaction()?;
            tx.execute_batch(sql)?;
            tx.pragma_update(None, "user_version", (i + 1) as i64)?;
            tx.commit()?;
        }
        let fast = Connection::open(data_dir.join("tubehex.sqlite3"))?;
        fast.busy_timeout(std::time::Duration::from_secs(10))?;
        fast.pragma_update(None, "synchronous", "NORMAL")?;
        Ok(SqliteStore {
            conn: Arc::new(Mutex::new(conn)),
            fast: Arc::new(Mutex::new(fast)),
            files: Arc::new(FileArea { root: jobs_dir }),
        })
    }

    /// Runs `f` with the durable connection on a blocking thread.
    fn with_conn<T, F>(&self, f: F) -> StoreFuture<'_, T>
    where
        T: Send + 'static,
        F: FnOnce(&mut Connection) -> StoreResult<T> + Send + 'static,
    {
        Self::run_on(self.conn.clone(), f)
    }

    /// Runs `f` with the fast connection (claims, progress) on a blocking thread.
    fn with_fast_conn<T, F>(&self, f: F) -> StoreFuture<'_, T>
    where
        T: Send + 'static,
        F: FnOnce(&mut Connection) -> StoreResult<T> + Send + 'static,
    {
        Self::run_on(self.fast.clone(), f)
    }

    fn run_on<'a, T, F>(conn: Arc<Mutex<Connection>>, f: F) -> StoreFuture<'a, T>
    where
        T: Send + 'static,
        F: FnOnce(&mut Connection) -> StoreResult<T> + Send + 'static,
    {
        Box::pin(async move {
            tokio::task::spawn_blocking(move || {
                let mut guard = conn.lock().unwrap_or_else(|e| e.into_inner());
                f(&mut guard)
            })
            .await
            .map_err(|e| StoreError::Task(e.to_string()))?
        })
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> String {
    // Serializing these plain data types cannot fail (no maps with non-string keys).
    serde_json::to_string(v).unwrap_or_else(|_| "null".into())
}

fn from_json<T: serde::de::DeserializeOwned>(id: &str, what: &str, s: &str) -> StoreResult<T> {
    serde_json::from_str(s).map_err(|e| StoreError::Corrupt {
        id: id.to_string(),
        detail: format!("{what}: {e}"),
    })
}

/// A row as read, decoded outside rusqlite's callback so JSON errors keep their message.
struct RawRow {
    id: String,
    owner: String,
    status: String,
    stage: Option<String>,
    progress: f64,
    attempts: i64,
    created_at: i64,
    started_at: Option<i64>,
    finished_at: Option<i64>,
    cancel_requested: bool,
    idempotency_key: Option<String>,
    request_hash: String,
    callback_url: Option<String>,
    options: String,
    input: String,
    warnings: String,
    error: Option<String>,
    result: Option<String>,
    seq: i64,
}

fn raw_row(r: &Row<'_>) -> rusqlite::Result<RawRow> {
    Ok(RawRow {
        id: r.get(0)?,
        owner: r.get(1)?,
        status: r.get(2)?,
        stage: r.get(3)?,
        progress: r.get(4)?,
        attempts: r.get(5)?,
        created_at: r.get(6)?,
        started_at: r.get(7)?,
        finished_at: r.get(8)?,
        cancel_requested: r.get(9)?,
        idempotency_key: r.get(10)?,
        request_hash: r.get(11)?,
        callback_url: r.get(12)?,
        options: r.get(13)?,
        input: r.get(14)?,
        warnings: r.get(15)?,
        error: r.get(16)?,
        result: r.get(17)?,
        seq: r.get(18)?,
    })
}

fn decode(raw: RawRow) -> StoreResult<(JobRecord, i64)> {
    let id = raw.id.as_str();
    let corrupt = |detail: String| StoreError::Corrupt {
        id: id.to_string(),
        detail,
    };
    let record = JobRecord {
        id: raw.id.parse().map_err(|e| corrupt(format!("id: {e}")))?,
        owner: raw.owner.clone(),
        status: JobStatus::parse(&raw.status)
            .ok_or_else(|| corrupt(format!("status '{}'", raw.status)))?,
        stage: raw.stage,
        progress: raw.progress,
        attempts: raw.attempts.max(0) as u32,
        created_at: raw.created_at,
        started_at: raw.started_at,
        finished_at: raw.finished_at,
        cancel_requested: raw.cancel_requested,
        idempotency_key: raw.idempotency_key,
        request_hash: raw.request_hash,
        callback_url: raw.callback_url,
        options: from_json(id, "options", &raw.options)?,
        input: from_json(id, "input", &raw.input)?,
        warnings: from_json(id, "warnings", &raw.warnings)?,
        error: raw
            .error
            .as_deref()
            .map(|s| from_json(id, "error", s))
            .transpose()?,
        result: raw
            .result
            .as_deref()
            .map(|s| from_json(id, "result", s))
            .transpose()?,
    };
    Ok((record, raw.seq))
}

fn get_by_id(conn: &Connection, id: &str) -> StoreResult<Option<JobRecord>> {
    let raw = conn
        .query_row(
            &format!("SELECT {COLUMNS} FROM jobs WHERE id = ?1"),
            [id],
            raw_row,
        )
        .optional()?;
    raw.map(|r| decode(r).map(|(j, _)| j)).transpose()
}

fn encode_cursor(seq: i64) -> String {
    use base64::Engine;
    base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(format!("seq:{seq}"))
}

fn decode_cursor(cursor: &str) -> StoreResult<i64> {
    use base64::Engine;
    let bytes = base64::engine::general_purpose::URL_SAFE_NO_PAD
        .decode(cursor)
        .map_err(|_| StoreError::BadCursor)?;
    let text = String::from_utf8(bytes).map_err(|_| StoreError::BadCursor)?;
    text.strip_prefix("seq:")
        .and_then(|n| n.parse().ok())
        .ok_or(StoreError::BadCursor)
}

impl JobStore for SqliteStore {
    fn insert(&self, job: JobRecord) -> StoreFuture<'_, Inserted> {
        self.with_conn(move |conn| {
            let tx = conn.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
            if let Some(key) = &job.idempotency_key {
                let existing: Option<String> = tx
                    .query_row(
                        "SELECT id FROM jobs WHERE owner = ?1 AND idempotency_key = ?2",
                        params![job.owner, key],
                        |r| r.get(0),
                    )
                    .optional()?;
                if let Some(id) = existing {
                    let found = get_by_id(&tx, &id)?;
                    tx.commit()?;
                    return match found {
                        Some(j) => Ok(Inserted::Existing(j)),
                        None => Err(StoreError::Corrupt {
                            id,
                            detail: "vanished during the transaction".into(),
                        }),
                    };
                }
            }
            tx.execute(
                "INSERT INTO jobs (id, owner, status, stage, progress, attempts, created_at, \
                 started_at, finished_at, cancel_requested, idempotency_key, request_hash, \
                 callback_url, options, input, warnings, error, result) \
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, \
                 ?17, ?18)",
                params![
                    job.id.to_string(),
                    job.owner,
                    job.status.as_str(),
                    job.stage,
                    job.progress,
                    job.attempts,
                    job.created_at,
                    job.started_at,
                    job.finished_at,
                    job.cancel_requested,
                    job.idempotency_key,
                    job.request_hash,
                    job.callback_url,
                    to_json(&job.options),
                    to_json(&job.input),
                    to_json(&job.warnings),
                    job.error.as_ref().map(to_json),
                    job.result.as_ref().map(to_json),
                ],
            )?;
            tx.commit()?;
            Ok(Inserted::New(job))
        })
    }

    fn get(&self, id: JobId) -> StoreFuture<'_, Option<JobRecord>> {
        self.with_conn(move |conn| get_by_id(conn, &id.to_string()))
    }

    fn find_by_key(&self, owner: String, key: String) -> StoreFuture<'_, Option<JobRecord>> {
        self.with_conn(move |conn| {
            let raw = conn
                .query_row(
                    &format!(
                        "SELECT {COLUMNS} FROM jobs WHERE owner = ?1 AND idempotency_key = ?2"
                    ),
                    params![owner, key],
                    raw_row,
                )
                .optional()?;
            raw.map(|r| decode(r).map(|(j, _)| j)).transpose()
        })
    }

    fn list(&self, q: ListQuery) -> StoreFuture<'_, ListPage> {
        self.with_conn(move |conn| {
            let before = match &q.cursor {
                Some(c) => decode_cursor(c)?,
                None => i64::MAX,
            };
            let limit = q.limit.max(1) as i64;
            let mut stmt = conn.prepare_cached(&format!(
                "SELECT {COLUMNS} FROM jobs WHERE owner = ?1 AND seq < ?2 \
                 AND (?3 IS NULL OR status = ?3) ORDER BY seq DESC LIMIT ?4"
            ))?;
            let rows = stmt
                .query_map(
                    params![q.owner, before, q.status.map(|s| s.as_str()), limit + 1],
                    raw_row,
                )?
                .collect::<Result<Vec<_>, _>>()?;
            let mut jobs = Vec::with_capacity(rows.len());
            let mut last_seq = None;
            let more = rows.len() as i64 > limit;
            for raw in rows.into_iter().take(limit as usize) {
                let (job, seq) = decode(raw)?;
                last_seq = Some(seq);
                jobs.push(job);
            }
            Ok(ListPage {
                jobs,
                next_cursor: if more {
                    last_seq.map(encode_cursor)
                } else {
                    None
                },
            })
        })
    }

    fn claim(&self, id: JobId) -> StoreFuture<'_, Option<JobRecord>> {
        self.with_fast_conn(move |conn| {
            let id = id.to_string();
            let n = conn.execute(
                "UPDATE jobs SET status = 'running', attempts = attempts + 1, started_at = ?2, \
                 stage = NULL, progress = 0 WHERE id = ?1 AND status = 'queued'",
                params![id, now_ms()],
            )?;
            if n == 0 {
                return Ok(None);
            }
            get_by_id(conn, &id)
        })
    }

    fn set_progress(&self, id: JobId, stage: String, progress: f64) -> StoreFuture<'_, ()> {
        self.with_fast_conn(move |conn| {
            conn.execute(
                "UPDATE jobs SET stage = ?2, progress = ?3 WHERE id = ?1 AND status = 'running'",
                params![id.to_string(), stage, progress],
            )?;
            Ok(())
        })
    }

    fn finish(&self, id: JobId, how: Finish) -> StoreFuture<'_, Option<JobRecord>> {
        self.with_conn(move |conn| {
            let id = id.to_string();
            let now = now_ms();
            let n = match &how {
                Finish::Succeeded(result) => conn.execute(
                    "UPDATE jobs SET status = 'succeeded', finished_at = ?2, progress = 1, \
                     result = ?3, error = NULL, callback_pending = callback_url IS NOT NULL \
                     WHERE id = ?1 AND status = 'running' AND cancel_requested = 0",
                    params![id, now, to_json(result)],
                )?,
                Finish::Failed(err) => conn.execute(
                    "UPDATE jobs SET status = 'failed', finished_at = ?2, error = ?3, \
                     callback_pending = callback_url IS NOT NULL \
                     WHERE id = ?1 AND status = 'running'",
                    params![id, now, to_json(err)],
                )?,
                Finish::Canceled => conn.execute(
                    "UPDATE jobs SET status = 'canceled', finished_at = ?2, \
                     callback_pending = callback_url IS NOT NULL \
                     WHERE id = ?1 AND status = 'running'",
                    params![id, now],
                )?,
                Finish::Requeue => conn.execute(
                    "UPDATE jobs SET status = 'queued', stage = NULL, progress = 0, \
                     started_at = NULL, attempts = max(attempts - 1, 0) \
                     WHERE id = ?1 AND status = 'running'",
                    params![id],
                )?,
            };
            if n == 0 {
                return Ok(None);
            }
            get_by_id(conn, &id)
        })
    }

    fn cancel(&self, id: JobId) -> StoreFuture<'_, CancelOutcome> {
        self.with_conn(move |conn| {
            let id = id.to_string();
            let tx = conn.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
            let Some(job) = get_by_id(&tx, &id)? else {
                return Ok(CancelOutcome::NotFound);
            };
            let outcome = match job.status {
                JobStatus::Queued => {
                    tx.execute(
                        "UPDATE jobs SET status = 'canceled', finished_at = ?2 WHERE id = ?1",
                        params![id, now_ms()],
                    )?;
                    CancelOutcome::Canceled(get_by_id(&tx, &id)?.unwrap_or(job))
                }
                JobStatus::Running => {
                    tx.execute(
                        "UPDATE jobs SET cancel_requested = 1 WHERE id = ?1",
                        params![id],
                    )?;
                    CancelOutcome::Requested(get_by_id(&tx, &id)?.unwrap_or(job))
                }
                _ => CancelOutcome::Finished(job),
            };
            tx.commit()?;
            Ok(outcome)
        })
    }

    fn delete(&self, id: JobId) -> StoreFuture<'_, bool> {
        let files = self.files.clone();
        Box::pin(async move {
            let removed = self
                .with_conn(move |conn| {
                    Ok(conn.execute("DELETE FROM jobs WHERE id = ?1", [id.to_string()])? > 0)
                })
                .await?;
            tokio::task::spawn_blocking(move || files.remove_job(id))
                .await
                .map_err(|e| StoreError::Task(e.to_string()))??;
            Ok(removed)
        })
    }

    fn recover(&self, max_attempts: u32) -> StoreFuture<'_, Recovery> {
        self.with_conn(move |conn| {
            let tx = conn.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
            let failure = JobFailure::new(
                "interrupted",
                format!(
                    "the service stopped during each of {max_attempts} attempts \
                     (crash or kill); giving up"
                ),
            );
            let canceled = tx.execute(
                "UPDATE jobs SET status = 'canceled', finished_at = ?1 \
                 WHERE status = 'running' AND cancel_requested = 1",
                params![now_ms()],
            )?;
            let failed = tx.execute(
                "UPDATE jobs SET status = 'failed', finished_at = ?1, error = ?2 \
                 WHERE status = 'running' AND attempts >= ?3",
                params![now_ms(), to_json(&failure), max_attempts],
            )?;
            let requeued = tx.execute(
                "UPDATE jobs SET status = 'queued', stage = NULL, progress = 0 \
                 WHERE status = 'running'",
                [],
            )?;
            let ids: Vec<String> = {
                let mut stmt =
                    tx.prepare("SELECT id FROM jobs WHERE status = 'queued' ORDER BY seq")?;
                stmt.query_map([], |r| r.get(0))?
                    .collect::<Result<_, _>>()?
            };
            tx.commit()?;
            let queued = ids
                .iter()
                .map(|s| {
                    s.parse().map_err(|e| StoreError::Corrupt {
                        id: s.clone(),
                        detail: format!("id: {e}"),
                    })
                })
                .collect::<StoreResult<Vec<JobId>>>()?;
            Ok(Recovery {
                queued,
                requeued,
                failed,
                canceled,
            })
        })
    }

    fn counts(&self) -> StoreFuture<'_, Vec<(JobStatus, u64)>> {
        self.with_conn(|conn| {
            let mut stmt =
                conn.prepare_cached("SELECT status, count(*) FROM jobs GROUP BY status")?;
            let rows: Vec<(String, i64)> = stmt
                .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
                .collect::<Result<_, _>>()?;
            Ok(JobStatus::ALL
                .iter()
                .map(|s| {
                    let n = rows
                        .iter()
                        .find(|(name, _)| name == s.as_str())
                        .map_or(0, |(_, n)| *n);
                    (*s, n.max(0) as u64)
                })
                .collect())
        })
    }

    fn put_file(&self, id: JobId, name: String, bytes: Bytes) -> StoreFuture<'_, ()> {
        let files = self.files.clone();
        Box::pin(async move {
            tokio::task::spawn_blocking(move || files.write(id, &name, &bytes))
                .await
                .map_err(|e| StoreError::Task(e.to_string()))?
        })
    }

    fn get_file(&self, id: JobId, name: String) -> StoreFuture<'_, Option<Bytes>> {
        let files = self.files.clone();
        Box::pin(async move {
            tokio::task::spawn_blocking(move || files.read(id, &name))
                .await
                .map_err(|e| StoreError::Task(e.to_string()))?
        })
    }

    fn open_file(&self, id: JobId, name: String) -> StoreFuture<'_, Option<FileStream>> {
        let path = self.files.dir(id).join(name);
        Box::pin(async move {
            match tokio::fs::File::open(&path).await {
                Ok(f) => {
                    let len = f
                        .metadata()
                        .await
                        .map_err(|source| StoreError::File {
                            path: path.clone(),
                            source,
                        })?
                        .len();
                    Ok(Some(FileStream {
                        len,
                        reader: Box::pin(f),
                    }))
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
                Err(source) => Err(StoreError::File { path, source }),
            }
        })
    }

    fn remove_file(&self, id: JobId, name: String) -> StoreFuture<'_, ()> {
        let path = self.files.dir(id).join(name);
        Box::pin(async move {
            match tokio::fs::remove_file(&path).await {
                Ok(()) => Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
                Err(source) => Err(StoreError::File { path, source }),
            }
        })
    }

    fn check(&self) -> StoreFuture<'_, ()> {
        self.with_conn(|conn| {
            conn.query_row("SELECT 1", [], |_| Ok(()))?;
            Ok(())
        })
    }

    fn callback_done(&self, id: JobId) -> StoreFuture<'_, ()> {
        self.with_conn(move |conn| {
            conn.execute(
                "UPDATE jobs SET callback_pending = 0 WHERE id = ?1",
                [id.to_string()],
            )?;
            Ok(())
        })
    }

    fn pending_callbacks(&self) -> StoreFuture<'_, Vec<JobRecord>> {
        self.with_conn(|conn| {
            let mut stmt = conn.prepare(&format!(
                "SELECT {COLUMNS} FROM jobs WHERE callback_pending = 1 \
                 AND status IN ('succeeded', 'failed', 'canceled') ORDER BY seq"
            ))?;
            let raws = stmt
                .query_map([], raw_row)?
                .collect::<Result<Vec<_>, _>>()?;
            raws.into_iter()
                .map(|r| decode(r).map(|(j, _)| j))
                .collect()
        })
    }
}

/// Job files under `<data>/jobs/<id>/`, written atomically.
struct FileArea {
    root: PathBuf,
}

impl FileArea {
    fn dir(&self, id: JobId) -> PathBuf {
        self.root.join(id.to_string())
    }

    fn write(&self, id: JobId, name: &str, bytes: &[u8]) -> StoreResult<()> {
        let dir = self.dir(id);
        let err = |path: &Path| {
            let path = path.to_path_buf();
            move |source| StoreError::File { path, source }
        };
        std::fs::create_dir_all(&dir).map_err(err(&dir))?;
        write_atomic(&dir, name, bytes)
    }

    fn read(&self, id: JobId, name: &str) -> StoreResult<Option<Bytes>> {
        let path = self.dir(id).join(name);
        match std::fs::read(&path) {
            Ok(b) => Ok(Some(Bytes::from(b))),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(StoreError::File { path, source }),
        }
    }

    fn remove_job(&self, id: JobId) -> StoreResult<()> {
        let dir = self.dir(id);
        match std::fs::remove_dir_all(&dir) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(source) => Err(StoreError::File { path: dir, source }),
        }
    }
}

/// Writes `dir/name` atomically: a temporary file in `dir`, synced, renamed over the target,
/// then the folder synced so the rename survives a crash.
pub fn write_atomic(dir: &Path, name: &str, bytes: &[u8]) -> StoreResult<()> {
    use std::io::Write;
    let target = dir.join(name);
    let temp = dir.join(format!(".{name}.{}.tmp", uuid::Uuid::new_v4().simple()));
    let result = (|| {
        let mut f = std::fs::File::create(&temp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&temp, &target)?;
        // Directory fsync makes the rename durable; not every platform supports it.
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    result.map_err(|source| {
        let _ = std::fs::remove_file(&temp);
        StoreError::File {
            path: target,
            source,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::MeshOptions;
    use crate::service::job::JobInput;

    fn record(owner: &str, key: Option<&str>) -> JobRecord {
        JobRecord {
            id: JobId::random(),
            owner: owner.into(),
            status: JobStatus::Queued,
            stage: None,
            progress: 0.0,
            attempts: 0,
            created_at: now_ms(),
            started_at: None,
            finished_at: None,
            cancel_requested: false,
            idempotency_key: key.map(str::to_string),
            request_hash: "h".into(),
            callback_url: None,
            options: MeshOptions::DEFAULT,
            input: JobInput {
                format: Some("json".into()),
                filename: None,
                bytes: 1,
                vertices: 2,
                edges: 1,
                default_radius: None,
                surface: None,
            },
            warnings: vec![],
            error: None,
            result: None,
        }
    }

    #[tokio::test]
    async fn lifecycle_listing_and_recovery() {
        let dir = tempfile::tempdir().unwrap();
        let store = SqliteStore::open(dir.path()).unwrap();
        let mut ids = vec![];
        for _ in 0..5 {
            let j = record("a", None);
            ids.push(j.id);
            assert!(matches!(store.insert(j).await.unwrap(), Inserted::New(_)));
        }
        store.insert(record("b", None)).await.unwrap();
        // Newest first, two per page, only the owner's.
        let page = store
            .list(ListQuery {
                owner: "a".into(),
                status: None,
                limit: 2,
                cursor: None,
            })
            .await
            .unwrap();
        assert_eq!(
            page.jobs.iter().map(|j| j.id).collect::<Vec<_>>(),
            vec![ids[4], ids[3]]
        );
        let page2 = store
            .list(ListQuery {
                owner: "a".into(),
                status: None,
                limit: 10,
                cursor: page.next_cursor,
            })
            .await
            .unwrap();
        assert_eq!(page2.jobs.len(), 3);
        assert!(page2.next_cursor.is_none());
        // Claim, then "crash": recovery re-queues, and past the attempt limit fails.
        let claimed = store.claim(ids[0]).await.unwrap().unwrap();
        assert_eq!((claimed.status, claimed.attempts), (JobStatus::Running, 1));
        assert!(store.claim(ids[0]).await.unwrap().is_none());
        drop(store);
        let store = SqliteStore::open(dir.path()).unwrap();
        let rec = store.recover(2).await.unwrap();
        assert_eq!((rec.requeued, rec.failed, rec.queued.len()), (1, 0, 6));
        store.claim(ids[0]).await.unwrap().unwrap();
        let rec = store.recover(2).await.unwrap();
        assert_eq!((rec.requeued, rec.failed), (0, 1));
        let j = store.get(ids[0]).await.unwrap().unwrap();
        assert_eq!(j.status, JobStatus::Failed);
        assert_eq!(j.error.unwrap().code, "interrupted");
    }

    #[tokio::test]
    async fn idempotency_cancel_delete_files() {
        let dir = tempfile::tempdir().unwrap();
        let store = SqliteStore::open(dir.path()).unwrap();
        let first = record("a", Some("k"));
        let id = first.id;
        store.insert(first).await.unwrap();
        match store.insert(record("a", Some("k"))).await.unwrap() {
            Inserted::Existing(j) => assert_eq!(j.id, id),
            Inserted::New(_) => panic!("duplicate key accepted"),
        }
        // Another owner may reuse the key.
        assert!(matches!(
            store.insert(record("b", Some("k"))).await.unwrap(),
            Inserted::New(_)
        ));
        store
            .put_file(id, "input".into(), Bytes::from_static(b"abc"))
            .await
            .unwrap();
        assert_eq!(
            store.get_file(id, "input".into()).await.unwrap().as_deref(),
            Some(&b"abc"[..])
        );
        assert!(matches!(
            store.cancel(id).await.unwrap(),
            CancelOutcome::Canceled(_)
        ));
        assert!(matches!(
            store.cancel(id).await.unwrap(),
            CancelOutcome::Finished(_)
        ));
        assert!(store.delete(id).await.unwrap());
        assert!(store.get(id).await.unwrap().is_none());
        assert!(store.get_file(id, "input".into()).await.unwrap().is_none());
        assert!(!store.delete(id).await.unwrap());
        assert!(matches!(
            store
                .list(ListQuery {
                    owner: "a".into(),
                    status: None,
                    limit: 1,
                    cursor: Some("zz".into())
                })
                .await,
            Err(StoreError::BadCursor)
        ));
    }
}
