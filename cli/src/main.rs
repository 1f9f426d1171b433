//! `trocar`: humanoid base placement and tool-mount planning for laparoscopic surgery.
//!
//! Every subcommand is a thin adapter over `trocar-core`. Errors print one line and exit with 2.

use clap::{Parser, Subcommand};

mod cmd;
mod util;

#[derive(Parser)]
#[command(
    name = "trocar",
    version,
    about = "Humanoid base placement and tool-mount planning for laparoscopic surgery"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Robot model information.
    #[command(subcommand)]
    Robot(cmd::kin::RobotCmd),
    /// Forward kinematics of one arm: end-effector pose in the base frame.
    Fk(cmd::kin::FkArgs),
    /// Inverse kinematics of one arm.
    Ik(cmd::kin::IkArgs),
    /// Capability maps: build, inspect, query, picture, benchmark.
    #[command(subcommand)]
    Capmap(cmd::capmap::CapmapCmd),
    /// Surgical procedures: ports, tools, cone task spaces, tool-tip target sampling.
    #[command(subcommand)]
    Procedure(cmd::procedure::ProcedureCmd),
    /// Place the humanoids of a procedure (base, table height, tool mounts) and verify reach by IK.
    Place(cmd::place::PlaceArgs),
    /// Position-only bound of the worst port's reach over every admissible stance (no maps).
    Bound(cmd::bound::BoundArgs),
    /// The product's timings on this machine: cold and warm plans, port evaluation, IK, map build
    /// and query.
    Bench(cmd::bench::BenchArgs),
    /// Regenerate the reference's Table II on our models; writes report/.
    Reproduce(cmd::reproduce::ReproduceArgs),
}

fn main() {
    // Like any Unix filter: a closed stdout (`trocar ... | head`) ends the process quietly instead of
    // panicking on the failed write.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Robot(c) => cmd::kin::robot(c),
        Command::Fk(a) => cmd::kin::fk(a),
        Command::Ik(a) => cmd::kin::ik(a),
        Command::Capmap(c) => cmd::capmap::run(c),
        Command::Procedure(c) => cmd::procedure::run(c),
        Command::Place(a) => cmd::place::run(a),
        Command::Bound(a) => cmd::bound::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Reproduce(a) => cmd::reproduce::run(a),
    };
    if let Err(e) = result {
        // One line: the chain of causes joined.
        let msg = format!("{e:#}").replace('\n', " ");
        eprintln!("trocar: error: {msg}");
        std::process::exit(2);
    }
}
