//! The capability-map parameters of the nodes that load or build maps (`capmap_server`,
//! `placement`): declared and read in one place, so their names, defaults and checks agree.

use crate::params::{ParamSpec, Params};
use crate::runtime::BoxError;
use ros2_client::ParameterValue as V;
use std::path::PathBuf;
use trocar::capmap::cache::cache_dir;
use trocar::capmap::{BuildOptions, GridParams};

/// `grid.voxel`, `grid.directions`, `grid.rolls` (default: the reference grid), `build.samples`
/// (default `samples`; 0: until converged), `build.seed` and `cache_dir`.
pub fn specs(samples: i64) -> Vec<ParamSpec> {
    let g = GridParams::default();
    vec![
        ParamSpec::new(
            "grid.voxel",
            V::Double(g.voxel),
            "capability-map voxel edge [m]",
        ),
        ParamSpec::new(
            "grid.directions",
            V::Integer(g.directions.into()),
            "capability-map approach directions",
        ),
        ParamSpec::new(
            "grid.rolls",
            V::Integer(g.rolls.into()),
            "capability-map roll bins",
        ),
        ParamSpec::new(
            "build.samples",
            V::Integer(samples),
            "samples of a map build when a map is not cached; 0: until converged",
        ),
        ParamSpec::new(
            "build.seed",
            V::Integer(BuildOptions::default().seed as i64),
            "map build seed",
        ),
        ParamSpec::new(
            "cache_dir",
            V::String(String::new()),
            "map cache directory; empty: $TROCAR_CACHE_DIR or ~/.cache/trocar",
        ),
    ]
}

/// Build options (grid, samples, seed) and cache directory of the [`specs`] parameters; a bad grid
/// is an error naming what is wrong.
pub fn read(p: &Params) -> Result<(BuildOptions, PathBuf), BoxError> {
    let grid = GridParams {
        voxel: p.f64("grid.voxel"),
        directions: u32::try_from(p.u64("grid.directions")?)?,
        rolls: u32::try_from(p.u64("grid.rolls")?)?,
    };
    grid.validate()?;
    let samples = p.u64("build.samples")?;
    let cache = match p.string("cache_dir") {
        s if s.is_empty() => cache_dir(),
        s => PathBuf::from(s),
    };
    Ok((
        BuildOptions {
            grid,
            samples: (samples > 0).then_some(samples),
            seed: p.i64("build.seed") as u64,
            ..BuildOptions::default()
        },
        cache,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::args::RosArgs;

    fn load(args: &[&str]) -> Result<(BuildOptions, PathBuf), BoxError> {
        let mut a = vec!["--ros-args".to_string()];
        for x in args {
            a.extend(["-p".to_string(), x.to_string()]);
        }
        let args = RosArgs::parse(a).unwrap();
        let (p, warnings) = Params::load(&specs(1 << 20), &args, "/placement", "placement")?;
        assert!(warnings.is_empty(), "{warnings:?}");
        read(&p)
    }

    #[test]
    fn defaults_overrides_and_bad_grids() {
        let (o, cache) = load(&[]).unwrap();
        assert_eq!(o.grid, GridParams::default());
        assert_eq!(o.samples, Some(1 << 20));
        assert_eq!(o.seed, BuildOptions::default().seed);
        assert_eq!(cache, cache_dir());
        let (o, cache) = load(&[
            "grid.voxel:=0.05",
            "grid.directions:=50",
            "grid.rolls:=8",
            "build.samples:=0",
            "build.seed:=7",
            "cache_dir:=/tmp/maps",
        ])
        .unwrap();
        assert_eq!(
            (o.grid.voxel, o.grid.directions, o.grid.rolls),
            (0.05, 50, 8)
        );
        assert_eq!((o.samples, o.seed), (None, 7));
        assert_eq!(cache, PathBuf::from("/tmp/maps"));
        for bad in ["grid.voxel:=0.0", "grid.rolls:=0", "grid.directions:=-3"] {
            let e = load(&[bad])
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(!e.is_empty(), "{bad} was accepted");
        }
    }
}
