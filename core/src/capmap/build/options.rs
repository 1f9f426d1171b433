//! What a build is asked to do: the sampler, the stopping rule and the completion phase, and the
//! settings key that names a built map in the cache.

use super::super::{CapmapError, GridParams};
use serde::{Deserialize, Serialize};

/// How joint configurations are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampler {
    /// Randomly shifted passes of a full-factorial joint grid (the default).
    Stratified,
    /// Independent uniform samples.
    Random,
}

impl Sampler {
    /// The sampler's name, as the CLI and the map's header spell it.
    pub fn name(self) -> &'static str {
        match self {
            Sampler::Stratified => "stratified",
            Sampler::Random => "random",
        }
    }
}

impl std::str::FromStr for Sampler {
    type Err = CapmapError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "stratified" => Ok(Sampler::Stratified),
            "random" => Ok(Sampler::Random),
            o => Err(CapmapError::BadOptions(format!(
                "unknown sampler '{o}' (stratified or random)"
            ))),
        }
    }
}

/// Build settings.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildOptions {
    /// The bins of the map.
    pub grid: GridParams,
    /// How the uniform configurations are drawn.
    pub sampler: Sampler,
    /// Seed of every random number of the build.
    pub seed: u64,
    /// Sample this many configurations and stop (no convergence rule). Stratified builds round
    /// to whole passes.
    pub samples: Option<u64>,
    /// Convergence: stop when doubling the samples grew the reachable bins by less than this.
    pub growth_threshold: f64,
    /// Samples at the first checkpoint (and the size of a stratified pass).
    pub first_checkpoint: u64,
    /// Never sample more than this (the build then reports `converged: false`).
    pub max_samples: u64,
    /// Refuse builds whose per-thread accumulators would exceed this many bytes in all.
    pub max_memory: u64,
    /// Completion phase (adaptive sampling around configurations that reached new bins);
    /// None: the initial sampler throughout.
    pub frontier: Option<Frontier>,
    /// Draw the initial sampler's configurations for the other arm and reflect them into this one
    /// (joint signs of [`crate::robot::Robot::mirror_signs`]): with the same seed, a right-arm
    /// build then samples the mirror images of a left-arm build's samples (common random
    /// numbers), and its completion takes seeds and neighbour bins in the order of their mirror
    /// images, so the two maps differ only where the model or the reflection does (and floating
    /// point at bin edges), not by sampling noise. Refused when the arms are not mirror images
    /// (kinematics or limits).
    pub mirrored_draws: bool,
}

/// The completion phase of a build (see the module documentation of [`super`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    /// Samples of the initial sampler before the phase starts (it starts at the first checkpoint
    /// at or after this count).
    pub after: u64,
    /// Damped least-squares steps towards each unreached neighbour bin of a seed, at most (a step
    /// follows only while the last one halved the residual).
    pub iterations: u32,
    /// Aim: the step targets this fraction of the neighbour bin's half-widths (< 1: inside it).
    pub aim: f64,
    /// Lattice neighbours of a direction tried as neighbour bins (at most 16).
    pub direction_neighbours: usize,
    /// Seeds per round: new bins found in a round seed the rounds after it.
    pub round_seeds: usize,
    /// Also try the rolls beside the matching roll at each neighbour direction (the diagonal
    /// neighbours in direction × roll). Off by default: they cost many configurations for few
    /// bins, since the flood reaches most of them through a direction step and a roll step (see
    /// BENCHMARKS.md). Headers written before the option had them (a missing field reads as on).
    #[serde(default = "diagonal_rolls_before_the_option")]
    pub diagonal_rolls: bool,
    /// Steps hold the joints they would carry past a limit at the limit and re-solve for the
    /// others, instead of clamping them. Off by default: more bins for a longer build (see
    /// BENCHMARKS.md). Not stored when off, so the default settings keep their key.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hold_limits: bool,
}

fn diagonal_rolls_before_the_option() -> bool {
    true
}

impl Default for Frontier {
    fn default() -> Self {
        Frontier {
            after: 1 << 22,
            iterations: 6,
            aim: 0.95,
            direction_neighbours: 6,
            round_seeds: 1 << 12,
            diagonal_rolls: false,
            hold_limits: false,
        }
    }
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            grid: GridParams::default(),
            sampler: Sampler::Stratified,
            seed: 0x5eed_ca9a,
            samples: None,
            growth_threshold: 0.01,
            first_checkpoint: 1 << 22,
            max_samples: 1 << 34,
            max_memory: 12 << 30,
            frontier: Some(Frontier::default()),
            mirrored_draws: false,
        }
    }
}

/// Revision of the build algorithm: raised whenever a change makes the same options build a
/// different map, so that maps cached by earlier revisions are not taken for this one's.
pub const BUILD_REVISION: u32 = 3;

impl BuildOptions {
    /// A short hash of everything that decides which map these options build (all but the grid,
    /// which names the cache file on its own, and the memory limit), with [`BUILD_REVISION`].
    ///
    /// ```
    /// use trocar::capmap::BuildOptions;
    /// let o = BuildOptions::default();
    /// let other = BuildOptions { seed: 1, ..BuildOptions::default() };
    /// assert_eq!(o.settings_key().len(), 8);
    /// assert_ne!(o.settings_key(), other.settings_key());
    /// ```
    pub fn settings_key(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut text = serde_json::json!({
            "revision": BUILD_REVISION,
            "sampler": self.sampler,
            "seed": self.seed,
            "samples": self.samples,
            "growth_threshold": self.growth_threshold,
            "first_checkpoint": self.first_checkpoint,
            "max_samples": self.max_samples,
            "frontier": self.frontier,
        });
        // (Only when set, so that the default settings keep their key.)
        if self.mirrored_draws {
            text["mirrored_draws"] = true.into();
        }
        let text = text.to_string();
        // (Hex like the model hash's, cut to 8 digits.)
        format!("{:x}", Sha256::digest(text.as_bytes()))[..8].to_string()
    }

    /// Refuse options no build can follow (the grid, the stopping rule, the completion).
    pub(crate) fn check(&self) -> Result<(), CapmapError> {
        self.grid.validate()?;
        if !(self.growth_threshold > 0.0 && self.growth_threshold < 1.0) {
            return Err(CapmapError::BadOptions(format!(
                "growth threshold {} is outside (0, 1)",
                self.growth_threshold
            )));
        }
        if self.samples == Some(0) || self.first_checkpoint == 0 {
            return Err(CapmapError::BadOptions(
                "the sample count must be positive".into(),
            ));
        }
        if let Some(fr) = &self.frontier {
            if fr.iterations == 0 || fr.round_seeds == 0 || !(fr.aim > 0.0 && fr.aim <= 1.0) {
                return Err(CapmapError::BadOptions(format!(
                    "frontier: iterations and round_seeds must be positive and aim in (0, 1] ({fr:?})"
                )));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Headers written before `diagonal_rolls` existed were built with the diagonals: their
    /// metadata must read as such, while new builds default to face neighbours only.
    #[test]
    fn frontier_without_the_diagonal_field_reads_as_diagonals_on() {
        let mut old = serde_json::to_value(Frontier::default()).unwrap();
        assert_eq!(old["diagonal_rolls"], false);
        old.as_object_mut().unwrap().remove("diagonal_rolls");
        let read: Frontier = serde_json::from_value(old).unwrap();
        assert!(read.diagonal_rolls);
        assert_eq!(
            Frontier {
                diagonal_rolls: false,
                ..read
            },
            Frontier::default()
        );
    }

    /// The settings key names cached files: the default options' key must not drift (every
    /// cached map would be rebuilt), and `hold_limits` keys another map only when on.
    #[test]
    fn default_settings_keep_their_key_and_hold_limits_keys_another_map() {
        let off = serde_json::to_value(Frontier::default()).unwrap();
        assert!(off.get("hold_limits").is_none(), "{off}");
        assert_eq!(BuildOptions::default().settings_key(), "fe788667");
        let on = Frontier {
            hold_limits: true,
            ..Frontier::default()
        };
        let text = serde_json::to_value(&on).unwrap();
        assert_eq!(text["hold_limits"], true);
        assert_eq!(serde_json::from_value::<Frontier>(text).unwrap(), on);
        let with = BuildOptions {
            frontier: Some(on),
            ..BuildOptions::default()
        };
        assert_ne!(with.settings_key(), BuildOptions::default().settings_key());
        let read: Frontier = serde_json::from_value(off).unwrap();
        assert!(!read.hold_limits);
    }
}
