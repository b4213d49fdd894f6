//! The bounded job queue and the workers that drain it.
//!
//! Accepting a job takes a [`Reservation`] first (503 when the queue is full), stores the job,
//! then commits the reservation. Worker threads (`--workers`, plain OS threads, never tokio's)
//! pop job ids and run them with [`Runner::run`]: the pipeline runs inside a dedicated rayon
//! pool (`--threads`), so meshing never blocks the HTTP side. The store stays the source of
//! truth: the in-memory queue only orders work, and a restart rebuilds it from the store.
//!
//! Each running job has a [`RunControl`]: the observer of the pipeline checks it (and the job's
//! deadline) between stages, so a cancel, a DELETE, the time limit or a shutdown stops it.

use super::callback::Callbacks;
use super::config::Config;
use super::job::{
    INPUT_FILE, JobFailure, JobId, JobRecord, JobResult, MeshFile, SKELETON_FILE, SURFACE_FILE,
    StageTiming, mesh_file_name,
};
use super::store::{Finish, JobStore};
use super::surface::read_upload;
use crate::io::{MeshFormat, mesh_to_bytes};
use crate::pipeline::{
    MeshOptions, MeshOutput, Observer, PipelineError, mesh_skeleton, mesh_surface,
};
use crate::skeleton::{ReadOptions, Skeleton, SkeletonFormat, parse_skeleton};
use crate::surface::{SurfaceFormat, TriangleSurface};
use bytes::Bytes;
use sha2::Digest;
use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::runtime::Handle;

/// Why a running job should stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum StopReason {
    /// Keep going.
    None = 0,
    /// `POST /cancel`.
    Canceled = 1,
    /// The service is shutting down: re-queue.
    Shutdown = 2,
    /// `DELETE`: drop everything.
    Deleted = 3,
}

/// The stop flag of one running job.
#[derive(Debug, Default)]
pub struct RunControl {
    stop: AtomicU8,
}

impl RunControl {
    /// Asks the job to stop; the first reason wins, except that a shutdown never overrides a
    /// user's cancel or delete.
    pub fn request(&self, reason: StopReason) {
        let _ = self.stop.compare_exchange(
            StopReason::None as u8,
            reason as u8,
            Ordering::SeqCst,
            Ordering::SeqCst,
        );
        if reason == StopReason::Deleted {
            self.stop.store(reason as u8, Ordering::SeqCst);
        }
    }

    /// The current request.
    pub fn reason(&self) -> StopReason {
        match self.stop.load(Ordering::SeqCst) {
            1 => StopReason::Canceled,
            2 => StopReason::Shutdown,
            3 => StopReason::Deleted,
            _ => StopReason::None,
        }
    }
}

/// Why a reservation was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReserveError {
    /// `capacity` jobs are already waiting.
    Full {
        /// The capacity.
        capacity: usize,
    },
    /// The queue no longer accepts jobs (shutdown).
    Closed,
}

struct Inner {
    pending: VecDeque<JobId>,
    reserved: usize,
    closed: bool,
    running: HashMap<JobId, Arc<RunControl>>,
}

/// The bounded in-memory queue of job ids, and the registry of running jobs.
pub struct JobQueue {
    inner: Mutex<Inner>,
    ready: Condvar,
    capacity: usize,
}

/// A place in the queue, held while the job is being stored. Dropping it gives the place back.
pub struct Reservation {
    queue: Arc<JobQueue>,
    committed: bool,
}

impl Reservation {
    /// Puts the stored job in the place.
    pub fn commit(mut self, id: JobId) {
        self.committed = true;
        let mut inner = self.queue.lock();
        inner.reserved = inner.reserved.saturating_sub(1);
        inner.pending.push_back(id);
        drop(inner);
        self.queue.ready.notify_one();
    }
}

impl Drop for Reservation {
    fn drop(&mut self) {
        if !self.committed {
            let mut inner = self.queue.lock();
            inner.reserved = inner.reserved.saturating_sub(1);
        }
    }
}

impl JobQueue {
    /// An empty queue holding at most `capacity` waiting jobs.
    pub fn new(capacity: usize) -> Arc<JobQueue> {
        Arc::new(JobQueue {
            inner: Mutex::new(Inner {
                pending: VecDeque::new(),
                reserved: 0,
                closed: false,
                running: HashMap::new(),
            }),
            ready: Condvar::new(),
            capacity,
        })
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Takes a place for a job about to be stored.
    pub fn reserve(self: &Arc<Self>) -> Result<Reservation, ReserveError> {
        let mut inner = self.lock();
        if inner.closed {
            return Err(ReserveError::Closed);
        }
        if inner.pending.len() + inner.reserved >= self.capacity {
            return Err(ReserveError::Full {
                capacity: self.capacity,
            });
        }
        inner.reserved += 1;
        Ok(Reservation {
            queue: self.clone(),
            committed: false,
        })
    }

    /// Queues a stored job regardless of capacity (restart recovery).
    pub fn push(&self, id: JobId) {
        self.lock().pending.push_back(id);
        self.ready.notify_one();
    }

    /// Removes a waiting job (canceled or deleted); true if it was waiting.
    pub fn remove(&self, id: JobId) -> bool {
        let mut inner = self.lock();
        let before = inner.pending.len();
        inner.pending.retain(|j| *j != id);
        inner.pending.len() != before
    }

    /// The next job, without waiting.
    pub fn try_pop(&self) -> Option<JobId> {
        let mut inner = self.lock();
        if inner.closed {
            return None;
        }
        inner.pending.pop_front()
    }

    /// The next job, waiting for one; `None` once the queue is closed.
    pub fn pop_blocking(&self) -> Option<JobId> {
        let mut inner = self.lock();
        loop {
            if inner.closed {
                return None;
            }
            if let Some(id) = inner.pending.pop_front() {
                return Some(id);
            }
            inner = self.ready.wait(inner).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Stops handing out jobs and accepting new ones; waiting jobs stay queued in the store.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// Whether [`JobQueue::close`] was called.
    pub fn is_closed(&self) -> bool {
        self.lock().closed
    }

    /// Jobs waiting.
    pub fn depth(&self) -> usize {
        self.lock().pending.len()
    }

    /// Jobs running.
    pub fn running(&self) -> usize {
        self.lock().running.len()
    }

    fn register(&self, id: JobId) -> Arc<RunControl> {
        let control = Arc::new(RunControl::default());
        self.lock().running.insert(id, control.clone());
        control
    }

    fn unregister(&self, id: JobId) {
        self.lock().running.remove(&id);
    }

    /// Asks a running job to stop; false if it is not running here.
    pub fn stop(&self, id: JobId, reason: StopReason) -> bool {
        match self.lock().running.get(&id) {
            Some(c) => {
                c.request(reason);
                true
            }
            None => false,
        }
    }

    /// Asks every running job to stop.
    pub fn stop_all(&self, reason: StopReason) {
        for c in self.lock().running.values() {
            c.request(reason);
        }
    }
}

/// What [`Runner::run_next`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunOutcome {
    /// Ran this job (to whatever end).
    Ran(JobId),
    /// The queue was empty.
    Empty,
}

/// Runs jobs: claims them in the store, meshes them in the rayon pool, stores the result.
#[derive(Clone)]
pub struct Runner {
    store: Arc<dyn JobStore>,
    queue: Arc<JobQueue>,
    pool: Arc<rayon::ThreadPool>,
    rt: Handle,
    config: Arc<Config>,
    callbacks: Callbacks,
}

/// How the pipeline part of a run ended.
enum RunEnd {
    Done(Box<JobResult>),
    Failed(JobFailure),
    Stopped(StopReason),
}

/// A job's progress from the index of the stage running: the stages plus one for writing the
/// files, never falling. The retries do not run in the list's order (a surface job's padding
/// retry can follow its pose retry, or come before it): a stage earlier in the list than one
/// seen before counts as that one.
#[derive(Debug, Default)]
struct Progress {
    furthest: std::sync::atomic::AtomicUsize,
}

impl Progress {
    /// The fraction done when stage `index` of `count` starts.
    fn at(&self, index: usize, count: usize) -> f64 {
        let index = self.furthest.fetch_max(index, Ordering::SeqCst).max(index);
        index.min(count) as f64 / (count + 1) as f64
    }
}

struct JobObserver<'a> {
    id: JobId,
    /// The pipeline's stage count, as last told (writing the files comes after).
    stages: std::sync::atomic::AtomicUsize,
    progress: Progress,
    control: &'a RunControl,
    deadline: Instant,
    store: &'a dyn JobStore,
    rt: &'a Handle,
}

impl Observer for JobObserver<'_> {
    /// Progress counts the pipeline's stages plus one for writing the files. The pipeline's
    /// count leaves out some optional stages (`untangle`, `subdivide`, `refine`, `pad`), so
    /// an index can pass it: progress is capped below the write stage's. It never falls
    /// ([`Progress`]).
    fn stage(&self, name: &'static str, index: usize, count: usize) {
        self.stages.store(count, Ordering::SeqCst);
        let progress = self.progress.at(index, count);
        if let Err(e) =
            self.rt
                .block_on(self.store.set_progress(self.id, name.to_string(), progress))
        {
            tracing::warn!(job = %self.id, error = %e, "cannot record progress");
        }
    }
    fn canceled(&self) -> bool {
        self.control.reason() != StopReason::None || Instant::now() >= self.deadline
    }
}

impl Runner {
    /// A runner over these parts; `rt` is the runtime the store's futures need.
    pub fn new(
        store: Arc<dyn JobStore>,
        queue: Arc<JobQueue>,
        pool: Arc<rayon::ThreadPool>,
        rt: Handle,
        config: Arc<Config>,
        callbacks: Callbacks,
    ) -> Runner {
        Runner {
            store,
            queue,
            pool,
            rt,
            config,
            callbacks,
        }
    }

    /// Runs the next queued job, if any, on the calling thread (which must not be a runtime
    /// thread). Tests drain the queue with it.
    pub fn run_next(&self) -> RunOutcome {
        match self.queue.try_pop() {
            Some(id) => {
                self.run(id);
                RunOutcome::Ran(id)
            }
            None => RunOutcome::Empty,
        }
    }

    /// Runs one job to its end. Never panics: a panic inside the pipeline fails the job.
    pub fn run(&self, id: JobId) {
        let job = match self.rt.block_on(self.store.claim(id)) {
            Ok(Some(job)) => job,
            Ok(None) => return, // canceled or deleted while waiting
            Err(e) => {
                tracing::error!(job = %id, error = %e, "cannot claim job");
                return;
            }
        };
        let control = self.queue.register(id);
        let started = Instant::now();
        tracing::info!(job = %id, attempt = job.attempts, "job started");
        metrics::gauge!("tubehex_jobs_running").set(self.queue.running() as f64);
        let end = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            self.execute(&job, &control, started)
        }))
        .unwrap_or_else(|panic| {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            tracing::error!(job = %id, panic = %what, "the pipeline panicked");
            RunEnd::Failed(JobFailure::new(
                "internal",
                "the mesher failed unexpectedly on this input (a bug); please report it",
            ))
        });
        self.queue.unregister(id);
        metrics::gauge!("tubehex_jobs_running").set(self.queue.running() as f64);
        let finish = match end {
            RunEnd::Done(result) => Finish::Succeeded(result),
            RunEnd::Failed(f) => Finish::Failed(f),
            RunEnd::Stopped(StopReason::Shutdown) => Finish::Requeue,
            RunEnd::Stopped(StopReason::Deleted) => {
                let _ = self.rt.block_on(self.store.delete(id));
                return;
            }
            RunEnd::Stopped(_) => Finish::Canceled,
        };
        let requeue = matches!(finish, Finish::Requeue);
        let succeeded = matches!(finish, Finish::Succeeded(_));
        let mut ended = self.rt.block_on(self.store.finish(id, finish));
        if succeeded && matches!(ended, Ok(None)) {
            // A cancel arrived after the last check: it wins, the files go.
            self.remove_meshes(id);
            ended = self.rt.block_on(self.store.finish(id, Finish::Canceled));
        }
        match ended {
            Ok(Some(done)) => {
                if requeue {
                    tracing::info!(job = %id, "job re-queued for the next start");
                    return;
                }
                self.finished(&done, started.elapsed());
            }
            Ok(None) => {
                // Deleted while running: drop any files written meanwhile.
                let _ = self.rt.block_on(self.store.delete(id));
            }
            Err(e) => tracing::error!(job = %id, error = %e, "cannot record the end of a job"),
        }
    }

    fn finished(&self, job: &JobRecord, elapsed: Duration) {
        let status = job.status.as_str();
        tracing::info!(
            job = %job.id,
            status,
            ms = elapsed.as_secs_f64() * 1e3,
            error = job.error.as_ref().map(|e| e.detail.as_str()).unwrap_or(""),
            "job finished"
        );
        metrics::counter!("tubehex_jobs_finished_total", "status" => status).increment(1);
        metrics::histogram!("tubehex_job_duration_seconds", "status" => status)
            .record(elapsed.as_secs_f64());
        if let Some(result) = &job.result {
            for t in &result.timings_ms {
                metrics::histogram!("tubehex_stage_duration_seconds", "stage" => t.stage.clone())
                    .record(t.ms / 1e3);
            }
            if let Some(min) = result.quality.scaled_jacobian.min {
                metrics::histogram!("tubehex_job_min_scaled_jacobian").record(min);
            }
        }
        if let Some(url) = &job.callback_url {
            self.callbacks
                .deliver(&self.rt, url.clone(), job, self.store.clone());
        }
    }

    /// Removes the result files (meshes, skeleton) of a run that did not succeed (best
    /// effort).
    fn remove_meshes(&self, id: JobId) {
        for format in MeshFormat::ALL {
            let _ = self
                .rt
                .block_on(self.store.remove_file(id, mesh_file_name(format)));
        }
        let _ = self
            .rt
            .block_on(self.store.remove_file(id, SKELETON_FILE.to_string()));
    }

    /// A stored input file of a job, whole.
    fn input_file(&self, id: JobId, name: &str) -> Result<Bytes, JobFailure> {
        match self.rt.block_on(self.store.get_file(id, name.to_string())) {
            Ok(Some(b)) => Ok(b),
            Ok(None) => Err(JobFailure::new(
                "internal",
                format!("the {name} input file is missing"),
            )),
            Err(e) => {
                tracing::error!(job = %id, file = name, error = %e, "cannot read input");
                Err(JobFailure::new(
                    "internal",
                    format!("cannot read the {name} input file"),
                ))
            }
        }
    }

    /// The job's skeleton (`None` for a job that extracts it) and surface (`None` for a
    /// skeleton job), read again from the stored files as at acceptance.
    #[allow(clippy::type_complexity)]
    fn inputs(
        &self,
        job: &JobRecord,
    ) -> Result<(Option<Skeleton>, Option<TriangleSurface>), JobFailure> {
        let skeleton = match &job.input.format {
            None => None,
            Some(name) => {
                let bytes = self.input_file(job.id, INPUT_FILE)?;
                let format = name
                    .parse::<SkeletonFormat>()
                    .unwrap_or(SkeletonFormat::Json);
                let read = ReadOptions {
                    default_radius: job.input.default_radius,
                };
                match parse_skeleton(&bytes, format, &read) {
                    Ok((s, _)) => Some(s),
                    Err(e) => return Err(JobFailure::new("input", format!("skeleton: {e}"))),
                }
            }
        };
        let surface = match &job.input.surface {
            None => None,
            Some(input) => {
                let bytes = self.input_file(job.id, SURFACE_FILE)?;
                let format = input
                    .format
                    .parse::<SurfaceFormat>()
                    .map_err(|e| JobFailure::new("input", format!("surface: {e}")))?;
                // Accepted under the limit of that time: no limit now.
                match read_upload(&bytes, format, u64::MAX) {
                    Ok(checked) => Some(checked.surface),
                    Err(e) => {
                        return Err(JobFailure::new("input", format!("surface: {e}")));
                    }
                }
            }
        };
        if skeleton.is_none() && surface.is_none() {
            return Err(JobFailure::new(
                "input",
                "the job has neither a skeleton nor a surface",
            ));
        }
        Ok((skeleton, surface))
    }

    fn execute(&self, job: &JobRecord, control: &RunControl, started: Instant) -> RunEnd {
        let deadline = started + self.config.limits.job_timeout;
        let observer = JobObserver {
            id: job.id,
            stages: std::sync::atomic::AtomicUsize::new(0),
            progress: Progress::default(),
            control,
            deadline,
            store: self.store.as_ref(),
            rt: &self.rt,
        };
        let stopped = |reason: StopReason| {
            if reason == StopReason::None {
                RunEnd::Failed(JobFailure::new(
                    "time_limit",
                    format!(
                        "the job ran longer than the time limit of {} s",
                        self.config.limits.job_timeout.as_secs()
                    ),
                ))
            } else {
                RunEnd::Stopped(reason)
            }
        };
        if job.cancel_requested {
            return RunEnd::Stopped(StopReason::Canceled);
        }
        let (skeleton, surface) = match self.inputs(job) {
            Ok(inputs) => inputs,
            Err(f) => return RunEnd::Failed(f),
        };
        let limits = &self.config.limits;
        // A finer surface mesh the service would refuse for its size is neither made nor kept.
        let options = MeshOptions {
            finer_level_max_hexes: job.options.finer_level_max_hexes.min(limits.max_hexes),
            ..job.options.clone()
        };
        let run = self.pool.install(|| match (&surface, &skeleton) {
            (Some(surface), skeleton) => {
                mesh_surface(surface, skeleton.as_ref(), &options, &observer)
            }
            (None, Some(skeleton)) => mesh_skeleton(skeleton, &options, &observer),
            (None, None) => Err(PipelineError::EmptySkeleton),
        });
        let out: MeshOutput = match run {
            Ok(out) => out,
            Err(PipelineError::Canceled { .. }) => return stopped(control.reason()),
            Err(e) => return RunEnd::Failed(JobFailure::new("pipeline", e.to_string())),
        };
        if out.report.hex_count > limits.max_hexes {
            return RunEnd::Failed(JobFailure::new(
                "result_too_large",
                format!(
                    "the mesh has {} hexes, more than the limit of {}",
                    out.report.hex_count, limits.max_hexes
                ),
            ));
        }
        if observer.canceled() {
            return stopped(control.reason());
        }
        let stages = observer.stages.load(Ordering::SeqCst);
        observer.stage("write", stages, stages);
        let t = Instant::now();
        // One format at a time: at most one file's bytes in memory besides the mesh.
        let mut result = JobResult::from_report(&out.report);
        let mut total = 0u64;
        for format in MeshFormat::ALL {
            let bytes = match mesh_to_bytes(&out.mesh, &out.scaled_jacobian, format) {
                Ok(b) => b,
                Err(e) => {
                    self.remove_meshes(job.id);
                    return RunEnd::Failed(JobFailure::new(
                        "internal",
                        format!("writing {format}: {e}"),
                    ));
                }
            };
            total += bytes.len() as u64;
            if total > limits.max_result_bytes {
                self.remove_meshes(job.id);
                return RunEnd::Failed(JobFailure::new(
                    "result_too_large",
                    format!(
                        "the mesh files take more than the limit of {} bytes",
                        limits.max_result_bytes
                    ),
                ));
            }
            result.files.push(MeshFile {
                format: format.name().to_string(),
                bytes: bytes.len() as u64,
                sha256: hex(&sha2::Sha256::digest(&bytes)),
            });
            if let Err(e) = self.rt.block_on(self.store.put_file(
                job.id,
                mesh_file_name(format),
                Bytes::from(bytes),
            )) {
                tracing::error!(job = %job.id, error = %e, "cannot store a mesh file");
                self.remove_meshes(job.id);
                return RunEnd::Failed(JobFailure::new("internal", "cannot store the mesh files"));
            }
            if observer.canceled() {
                self.remove_meshes(job.id);
                return stopped(control.reason());
            }
        }
        // The skeleton the mesh was built from: the extracted one, else the input.
        let used = out.extracted.as_ref().or(skeleton.as_ref());
        if let Some(sk) = used {
            let bytes = sk.to_json().into_bytes();
            if let Err(e) = self.rt.block_on(self.store.put_file(
                job.id,
                SKELETON_FILE.to_string(),
                Bytes::from(bytes),
            )) {
                tracing::error!(job = %job.id, error = %e, "cannot store the skeleton");
                self.remove_meshes(job.id);
                return RunEnd::Failed(JobFailure::new("internal", "cannot store the skeleton"));
            }
        }
        result.timings_ms.push(StageTiming {
            stage: "write".into(),
            ms: t.elapsed().as_secs_f64() * 1e3,
        });
        RunEnd::Done(Box::new(result))
    }
}

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        let _ = write!(s, "{b:02x}");
    }
    s
}

/// The worker threads.
pub struct Workers {
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Workers {
    /// Starts `n` worker threads popping from the runner's queue.
    pub fn start(runner: &Runner, n: usize) -> std::io::Result<Workers> {
        let mut threads = Vec::with_capacity(n);
        for i in 0..n {
            let runner = runner.clone();
            threads.push(
                std::thread::Builder::new()
                    .name(format!("tubehex-worker-{i}"))
                    .spawn(move || {
                        while let Some(id) = runner.queue.pop_blocking() {
                            runner.run(id);
                        }
                    })?,
            );
        }
        Ok(Workers { threads })
    }

    /// Waits for every worker to exit (after [`JobQueue::close`]). Blocking.
    pub fn join(self) {
        for t in self.threads {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reservations_bound_the_queue_and_close_stops_it() {
        let q = JobQueue::new(2);
        let a = q.reserve().unwrap();
        let b = q.reserve().unwrap();
        assert_eq!(q.reserve().err(), Some(ReserveError::Full { capacity: 2 }));
        drop(b); // given back
        let (ia, ic) = (JobId::random(), JobId::random());
        a.commit(ia);
        q.reserve().unwrap().commit(ic);
        assert_eq!(q.depth(), 2);
        assert!(q.reserve().is_err());
        assert!(q.remove(ic));
        assert_eq!(q.try_pop(), Some(ia));
        assert_eq!(q.try_pop(), None);
        q.push(ia);
        q.close();
        assert_eq!(q.pop_blocking(), None);
        assert_eq!(q.reserve().err(), Some(ReserveError::Closed));
    }

    #[test]
    fn progress_never_falls_and_stays_below_the_write() {
        let p = Progress::default();
        assert_eq!(p.at(0, 16), 0.0);
        assert_eq!(p.at(13, 16), 13.0 / 17.0);
        // A pose retry (15), then the padding retry it deferred (14).
        assert_eq!(p.at(15, 16), 15.0 / 17.0);
        assert_eq!(p.at(14, 16), 15.0 / 17.0);
        // An index past the count (a stage the count leaves out) is capped.
        assert_eq!(p.at(20, 16), 16.0 / 17.0);
    }

    #[test]
    fn stop_reasons_keep_the_user_s_request() {
        let c = RunControl::default();
        assert_eq!(c.reason(), StopReason::None);
        c.request(StopReason::Canceled);
        c.request(StopReason::Shutdown);
        assert_eq!(c.reason(), StopReason::Canceled);
        c.request(StopReason::Deleted);
        assert_eq!(c.reason(), StopReason::Deleted);
    }
}
