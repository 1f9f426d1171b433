//! `trocar-fuzz`: run the fuzz targets of `trocar_fuzz::targets`.
//!
//! `run` supervises: each target runs in a child process (`worker`), so that an input that hangs,
//! aborts on the allocation limit or overflows the stack is caught too; the child writes every input
//! to an in-flight file first, and the supervisor saves the one that killed it. `replay` runs given
//! files through a target; `seeds` writes the generated part of the seed corpus.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use trocar_fuzz::engine::{self, Options};
use trocar_fuzz::targets;

mod seeds;

#[derive(Parser)]
#[command(
    name = "trocar-fuzz",
    about = "Fuzz trocar's parsers and node requests (stable Rust)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// List the targets.
    List,
    /// Fuzz targets (all when none is named), each in a supervised child process.
    Run(RunArgs),
    /// Fuzz one target in this process (what `run` starts).
    #[command(hide = true)]
    Worker(RunArgs),
    /// Run files through a target and print each outcome.
    Replay { target: String, files: Vec<PathBuf> },
    /// Write the generated seeds (map files, messages) under DIR/<target>/.
    Seeds { dir: PathBuf },
}

#[derive(Args, Clone)]
struct RunArgs {
    targets: Vec<String>,
    /// Inputs per target (seeds included).
    #[arg(long, default_value_t = 1_000_000)]
    inputs: u64,
    /// Seconds per target at most.
    #[arg(long, default_value_t = 600.0)]
    seconds: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Time limit of one input.
    #[arg(long, default_value_t = 1000)]
    timeout_ms: u64,
    /// Seed corpus root (DIR/<target>/); also reads fuzz/regressions/<target>/.
    #[arg(long)]
    corpus: Option<PathBuf>,
    /// Where kept inputs, failures and in-flight files go.
    #[arg(long, default_value = "target/fuzz")]
    out: PathBuf,
    #[arg(long, hide = true)]
    inflight: Option<PathBuf>,
}

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn options(a: &RunArgs, target: &str) -> Options {
    let corpus = a
        .corpus
        .clone()
        .unwrap_or_else(|| manifest_dir().join("corpus"));
    Options {
        seed: a.seed,
        max_inputs: a.inputs,
        max_time: Duration::from_secs_f64(a.seconds),
        timeout: Duration::from_millis(a.timeout_ms),
        corpus: vec![
            corpus.join(target),
            manifest_dir().join("regressions").join(target),
        ],
        out: Some(a.out.join(target)),
        inflight: a.inflight.clone(),
    }
}

fn worker(a: &RunArgs) -> Result<bool> {
    let [name] = a.targets.as_slice() else {
        bail!("worker takes one target");
    };
    let t = targets::find(name).with_context(|| format!("no target '{name}'"))?;
    let stats = engine::fuzz(&t, &options(a, name));
    println!("{}", engine::summary(name, &stats));
    Ok(stats.failures.is_empty())
}

/// One target in a child; false when it failed (the input that killed a child is saved).
fn supervise(a: &RunArgs, name: &str) -> Result<bool> {
    std::fs::create_dir_all(a.out.join(name))?;
    let inflight = a.out.join(name).join("inflight");
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(exe);
    cmd.arg("worker").arg(name);
    cmd.args([
        "--inputs",
        &a.inputs.to_string(),
        "--seconds",
        &a.seconds.to_string(),
    ]);
    cmd.args([
        "--seed",
        &a.seed.to_string(),
        "--timeout-ms",
        &a.timeout_ms.to_string(),
    ]);
    cmd.arg("--out")
        .arg(&a.out)
        .arg("--inflight")
        .arg(&inflight);
    if let Some(c) = &a.corpus {
        cmd.arg("--corpus").arg(c);
    }
    let status = cmd.status()?;
    if status.success() {
        return Ok(true);
    }
    if status.code() == Some(1) {
        return Ok(false); // the worker reported its failures
    }
    let input = engine::read_inflight(&inflight).unwrap_or_default();
    let dir = a.out.join(name).join("failures");
    std::fs::create_dir_all(&dir)?;
    let path = dir.join(format!("killed-{:016x}", fxhash(&input)));
    std::fs::write(&path, &input)?;
    eprintln!(
        "trocar-fuzz: FAILURE killed: target {name}: the worker ended with {status}; the input is in {}",
        path.display()
    );
    Ok(false)
}

fn fxhash(b: &[u8]) -> u64 {
    b.iter().fold(0xcbf2_9ce4_8422_2325, |h, &x| {
        (h ^ x as u64).wrapping_mul(0x100_0000_01b3)
    })
}

fn replay(target: &str, files: &[PathBuf]) -> Result<bool> {
    let t = targets::find(target).with_context(|| format!("no target '{target}'"))?;
    // With RUST_BACKTRACE set, panics print as usual (with their backtrace).
    if std::env::var_os("RUST_BACKTRACE").is_none() {
        engine::quiet_panics();
    }
    let mut ok = true;
    for f in files {
        let input = std::fs::read(f).with_context(|| f.display().to_string())?;
        match engine::run_one(&t, &input) {
            Ok(Ok(())) => println!("{}: ok", f.display()),
            Ok(Err(e)) => println!("{}: refused: {e}", f.display()),
            Err(fail) => {
                ok = false;
                println!("{}: FAILURE {}: {}", f.display(), fail.kind, fail.message);
            }
        }
    }
    Ok(ok)
}

fn main() -> Result<()> {
    let ok = match Cli::parse().cmd {
        Cmd::List => {
            for t in targets::all() {
                println!("{:20} {}", t.name, t.about);
            }
            true
        }
        Cmd::Worker(a) => worker(&a)?,
        Cmd::Run(mut a) => {
            if a.targets.is_empty() {
                a.targets = targets::all().iter().map(|t| t.name.to_string()).collect();
            }
            let mut ok = true;
            for name in a.targets.clone() {
                targets::find(&name).with_context(|| format!("no target '{name}'"))?;
                ok &= supervise(&a, &name)?;
            }
            ok
        }
        Cmd::Replay { target, files } => replay(&target, &files)?,
        Cmd::Seeds { dir } => {
            seeds::write(Path::new(&dir))?;
            true
        }
    };
    if !ok {
        std::process::exit(1);
    }
    Ok(())
}
