//! Fuzzing trocar on stable Rust: targets for every parser and every request the ROS nodes accept
//! ([`targets`]), a mutation engine with coverage feedback ([`engine`], [`mutate`], [`cov`]), a
//! bounded allocator ([`alloc`]) and a structure-aware message generator ([`arb`]).
//!
//! The driver (`trocar-fuzz`, `src/main.rs`) runs them; `fuzz/README.md` tells how, and
//! `BENCHMARKS.md` records the long runs.

pub mod alloc;
pub mod arb;
pub mod cov;
pub mod engine;
pub mod mutate;
pub mod targets;
