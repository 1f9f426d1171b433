//! The fuzz loop: replay the seeds, then mutate corpus entries ([`crate::mutate`]) with a seeded
//! generator, run each child under `catch_unwind`, the bounded allocator ([`crate::alloc`]) and a
//! watchdog, and keep the children that reach new coverage ([`crate::cov`]) or, without coverage
//! instrumentation, a new kind of outcome.
//!
//! A failure is a panic, an error with an empty message, an input running longer than the time
//! limit (the watchdog ends the process), or one allocating more than [`crate::alloc::LIMIT`] (the
//! allocator aborts). The last two cannot be caught in-process: the input being run is always in
//! the in-flight file when one is given, for the supervising driver to save.

use crate::{alloc, cov, mutate};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::collections::{BTreeSet, HashSet};
use std::hash::{Hash, Hasher};
use std::os::unix::fs::FileExt;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Exit code of a process whose watchdog saw an input run past the time limit.
pub const HANG_EXIT: i32 = 70;

/// A fuzz target: a function of arbitrary bytes that returns a value or a clear error.
pub struct Target {
    pub name: &'static str,
    /// What the input is and what is run.
    pub about: &'static str,
    pub run: fn(&[u8]) -> Result<(), String>,
    /// Tokens of the input's format, inserted by the mutator.
    pub dict: &'static [&'static str],
    /// Text input (number and line mutations) or binary (word mutations).
    pub text: bool,
    /// Longest input tried.
    pub max_len: usize,
}

/// What one input did, when it did not fail.
pub type Outcome = Result<(), String>;

/// Why an input failed.
#[derive(Debug, Clone)]
pub struct Failure {
    pub kind: &'static str,
    pub message: String,
    pub input: Vec<u8>,
}

/// Budget and files of one run.
#[derive(Debug, Clone)]
pub struct Options {
    pub seed: u64,
    pub max_inputs: u64,
    pub max_time: Duration,
    pub timeout: Duration,
    /// Seed corpus directories (read, never written).
    pub corpus: Vec<PathBuf>,
    /// Where to write kept inputs and failures (`<dir>/queue`, `<dir>/failures`).
    pub out: Option<PathBuf>,
    /// The in-flight file: each input is written there before it runs.
    pub inflight: Option<PathBuf>,
}

/// Figures of one run.
#[derive(Debug, Clone, Default)]
pub struct Stats {
    pub inputs: u64,
    pub seeds: usize,
    pub corpus: usize,
    /// Edges hit and registered (both 0 without coverage instrumentation).
    pub edges_hit: usize,
    pub edges: usize,
    /// Distinct outcome kinds (the feedback without coverage).
    pub outcomes: usize,
    pub ok: u64,
    pub refused: u64,
    pub slowest: Duration,
    pub peak_bytes: usize,
    pub elapsed: Duration,
    pub failures: Vec<Failure>,
}

thread_local! {
    static PANIC: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

/// Record panic messages with their location instead of printing them.
pub fn quiet_panics() {
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(ToString::to_string)
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        let at = info
            .location()
            .map(|l| format!("{}:{}", l.file(), l.line()))
            .unwrap_or_default();
        PANIC.with(|p| *p.borrow_mut() = format!("{msg} at {at}"));
    }));
}

/// Run one input: its outcome, or the failure (a panic, or an error without a message).
pub fn run_one(t: &Target, input: &[u8]) -> Result<Outcome, Failure> {
    let r = catch_unwind(AssertUnwindSafe(|| (t.run)(input)));
    let fail = |kind, message| Failure {
        kind,
        message,
        input: input.to_vec(),
    };
    match r {
        Ok(Err(e)) if e.trim().is_empty() => Err(fail("empty-error", String::new())),
        Ok(o) => Ok(o),
        Err(payload) => {
            let recorded = PANIC.with(|p| std::mem::take(&mut *p.borrow_mut()));
            let message = if recorded.is_empty() {
                payload
                    .downcast_ref::<&str>()
                    .map(ToString::to_string)
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "non-string panic".into())
            } else {
                recorded
            };
            Err(fail("panic", message))
        }
    }
}

/// The kind of an outcome (the feedback without coverage): OK, or the first 32 letters of the
/// error's text outside quotes (no numbers, names or paths).
fn outcome_kind(o: &Outcome) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    match o {
        Ok(()) => "ok".hash(&mut h),
        Err(e) => {
            let mut quoted = false;
            let s: String = e
                .chars()
                .filter(|&c| {
                    if c == '\'' {
                        quoted = !quoted;
                    }
                    !quoted && c.is_ascii_alphabetic()
                })
                .take(32)
                .collect();
            s.hash(&mut h);
        }
    }
    h.finish()
}

/// Watches the running input; past the limit it reports and ends the process. The limit is on the
/// process's CPU time while one input runs (so a machine busy with other work does not make an
/// input "hang"), with a backstop of [`WALL_FACTOR`] times the limit in wall time (an input blocked
/// on a read).
struct Watchdog {
    /// Serial number of the running input; 0 when none runs.
    running: Arc<AtomicU64>,
    serial: u64,
    stop: Arc<AtomicBool>,
}

/// Wall-time backstop of the watchdog, in multiples of the CPU-time limit.
pub const WALL_FACTOR: u32 = 30;

/// CPU time (user + system) of this process, from `/proc/self/stat` (clock ticks of 10 ms).
fn cpu_time() -> Option<Duration> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    Some(Duration::from_millis(ticks * 10))
}

impl Watchdog {
    fn start(name: &'static str, timeout: Duration) -> Watchdog {
        let running = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (r, st) = (running.clone(), stop.clone());
        let tick = (timeout / 10).clamp(Duration::from_millis(10), Duration::from_millis(100));
        std::thread::spawn(move || {
            let (mut seen, mut since, mut cpu0) = (0u64, Instant::now(), cpu_time());
            while !st.load(Ordering::Relaxed) {
                std::thread::sleep(tick);
                let now = r.load(Ordering::Relaxed);
                if now == 0 || now != seen {
                    (seen, since, cpu0) = (now, Instant::now(), cpu_time());
                    continue;
                }
                let cpu = match (cpu_time(), cpu0) {
                    (Some(c), Some(c0)) => c.saturating_sub(c0),
                    _ => since.elapsed(),
                };
                if cpu > timeout || since.elapsed() > timeout * WALL_FACTOR {
                    eprintln!(
                        "trocar-fuzz: FAILURE hang: target {name}: an input ran past {} ms of CPU time ({} ms in all)",
                        timeout.as_millis(),
                        since.elapsed().as_millis()
                    );
                    std::process::exit(HANG_EXIT);
                }
            }
        });
        Watchdog {
            running,
            serial: 0,
            stop,
        }
    }

    fn begin(&mut self) {
        self.serial += 1;
        self.running.store(self.serial, Ordering::Relaxed);
    }

    fn end(&self) {
        self.running.store(0, Ordering::Relaxed);
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// The in-flight file: `[u64 length][bytes]`, rewritten before each input.
struct InFlight(std::fs::File);

impl InFlight {
    fn write(&self, input: &[u8]) {
        // Best effort: a failed write only loses the copy of a crashing input.
        let _ = self.0.write_all_at(input, 8);
        let _ = self.0.write_all_at(&(input.len() as u64).to_le_bytes(), 0);
    }
}

/// Read an in-flight file back (the input that was running when the process died).
pub fn read_inflight(path: &Path) -> Option<Vec<u8>> {
    let b = std::fs::read(path).ok()?;
    let n = u64::from_le_bytes(b.get(..8)?.try_into().ok()?) as usize;
    b.get(8..8 + n).map(<[u8]>::to_vec)
}

/// Files of `dirs` (not recursing), in name order.
pub fn read_corpus(dirs: &[PathBuf]) -> Vec<Vec<u8>> {
    let mut files = BTreeSet::new();
    for d in dirs {
        if let Ok(rd) = std::fs::read_dir(d) {
            files.extend(rd.flatten().map(|e| e.path()).filter(|p| p.is_file()));
        }
    }
    files.iter().filter_map(|p| std::fs::read(p).ok()).collect()
}

fn name_of(input: &[u8]) -> String {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    input.hash(&mut h);
    format!("{:016x}", h.finish())
}

fn save(dir: Option<&PathBuf>, sub: &str, input: &[u8]) -> Option<PathBuf> {
    let d = dir?.join(sub);
    std::fs::create_dir_all(&d).ok()?;
    let p = d.join(name_of(input));
    std::fs::write(&p, input).ok()?;
    Some(p)
}

/// The run's state: corpus, feedback, figures.
struct Run<'a> {
    t: &'a Target,
    o: &'a Options,
    corpus: Vec<Vec<u8>>,
    seen: cov::Seen,
    kinds: HashSet<u64>,
    failed: HashSet<String>,
    stats: Stats,
    dog: Watchdog,
    inflight: Option<InFlight>,
}

impl Run<'_> {
    /// Run `input`; true when it is kept (new coverage or outcome kind).
    fn exec(&mut self, input: &[u8]) -> bool {
        if let Some(f) = &self.inflight {
            f.write(input);
        }
        self.dog.begin();
        alloc::arm();
        let t0 = Instant::now();
        let r = run_one(self.t, input);
        let dt = t0.elapsed();
        let peak = alloc::disarm();
        self.dog.end();
        let s = &mut self.stats;
        s.inputs += 1;
        s.slowest = s.slowest.max(dt);
        s.peak_bytes = s.peak_bytes.max(peak);
        let new_edges = self.seen.update();
        match r {
            Ok(o) => {
                if o.is_ok() {
                    s.ok += 1;
                } else {
                    s.refused += 1;
                }
                let new_kind = self.kinds.insert(outcome_kind(&o));
                new_edges > 0 || new_kind
            }
            Err(f) => {
                // One report per panic site (its message up to the location).
                if self.failed.insert(f.message.clone()) {
                    let saved = save(self.o.out.as_ref(), "failures", input);
                    eprintln!(
                        "trocar-fuzz: FAILURE {}: target {}: {} (input {})",
                        f.kind,
                        self.t.name,
                        f.message,
                        saved.map_or("not saved".into(), |p| p.display().to_string())
                    );
                    self.stats.failures.push(f);
                }
                false
            }
        }
    }
}

/// Fuzz `t` within the budget of `o`.
pub fn fuzz(t: &Target, o: &Options) -> Stats {
    quiet_panics();
    cov::clear();
    let start = Instant::now();
    let inflight = o.inflight.as_ref().and_then(|p| {
        std::fs::OpenOptions::new()
            .create(true)
            .truncate(true)
            .read(true)
            .write(true)
            .open(p)
            .ok()
            .map(InFlight)
    });
    let mut run = Run {
        t,
        o,
        corpus: Vec::new(),
        seen: cov::Seen::default(),
        kinds: HashSet::new(),
        failed: HashSet::new(),
        stats: Stats::default(),
        dog: Watchdog::start(t.name, o.timeout),
        inflight,
    };
    let seeds = read_corpus(&o.corpus);
    run.stats.seeds = seeds.len();
    for s in seeds {
        run.exec(&s);
        run.corpus.push(s);
    }
    if run.corpus.is_empty() {
        run.corpus.push(Vec::new());
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(o.seed);
    while run.stats.inputs < o.max_inputs && start.elapsed() < o.max_time {
        let n = run.corpus.len();
        // Favour recent entries: they are the ones that reached new code.
        let i = if rng.random_bool(0.5) {
            n - 1 - rng.random_range(0..n.min(16))
        } else {
            rng.random_range(0..n)
        };
        let j = rng.random_range(0..n);
        let c = mutate::child(
            &mut rng,
            &run.corpus[i],
            &run.corpus[j],
            t.dict,
            t.text,
            t.max_len,
        );
        if run.exec(&c) {
            save(o.out.as_ref(), "queue", &c);
            run.corpus.push(c);
        }
    }
    let mut stats = run.stats.clone();
    stats.corpus = run.corpus.len();
    stats.edges = cov::edges();
    stats.edges_hit = run.seen.hit;
    stats.outcomes = run.kinds.len();
    stats.elapsed = start.elapsed();
    stats
}

/// One summary line of `s` (parsed back by the driver and the tests).
pub fn summary(name: &str, s: &Stats) -> String {
    format!(
        "trocar-fuzz: SUMMARY target={name} inputs={} seeds={} corpus={} edges={}/{} outcomes={} ok={} refused={} failures={} slowest_ms={:.1} peak_mib={:.1} seconds={:.1}",
        s.inputs,
        s.seeds,
        s.corpus,
        s.edges_hit,
        s.edges,
        s.outcomes,
        s.ok,
        s.refused,
        s.failures.len(),
        s.slowest.as_secs_f64() * 1e3,
        s.peak_bytes as f64 / (1 << 20) as f64,
        s.elapsed.as_secs_f64()
    )
}

/// Serialises in-process runs (the panic hook and the coverage counters are process-wide).
pub static LOCK: Mutex<()> = Mutex::new(());
