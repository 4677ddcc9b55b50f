//! Set-up shared by the bench binaries.

use grainbox::scene::config::{Origin, Scene};

/// The paper's scene (configs/lee_A0.01_f100.toml) with `n` disks in a box of width W = N/100
/// cm (at least 1): a bed about 20 layers deep for every N.
pub fn paper_scene(n: usize) -> Scene {
    let w = (n as f64 / 100.0).max(1.0);
    Scene::from_toml(
        include_str!("../../configs/lee_A0.01_f100.toml"),
        Origin::Default,
        &[format!("particles.count={n}"), format!("box.width={w}")],
    )
    .expect("bench scene is valid")
}

/// The paper's scene under the Hertz–Mindlin law (configs/lee_hertz.toml: k_n = k_s = 1.6667e7
/// dyn/cm², γ_n = 4.4323e4 1/(cm·s), μ = 0.2, shear truncation on) with `n` disks in a box of
/// width W = N/100 cm (at least 1), as [`paper_scene`].
#[allow(dead_code)] // (not every bench compares the laws)
pub fn hertz_scene(n: usize) -> Scene {
    let w = (n as f64 / 100.0).max(1.0);
    Scene::from_toml(
        include_str!("../../configs/lee_hertz.toml"),
        Origin::Default,
        &[format!("particles.count={n}"), format!("box.width={w}")],
    )
    .expect("bench scene is valid")
}

/// The whole number in environment variable `key`, else `default` (panics on anything else).
#[allow(dead_code)] // (not every bench reads the environment)
pub fn number(key: &str, default: usize) -> usize {
    match std::env::var(key) {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("{key} must be a whole number (got {v:?})")),
        Err(_) => default,
    }
}

/// The median of `v` (sorted in place; the upper one of the middle two for an even count).
#[allow(dead_code)] // (not every bench takes medians itself)
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
