//! The Brazil-nut effect (docs/physics.md §23): a large intruder's height in the bed over the
//! snapshots of a run, and the cycle it reaches the surface.

use crate::io::frames::FrameFile;

/// The intruder's way up, one value per snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct Intruder {
    /// The intruder's disk (the original numbering, the snapshots' order).
    pub index: usize,
    /// Its radius, cm.
    pub radius: f64,
    /// Drive cycles since the drive started at each snapshot.
    pub cycles: Vec<f64>,
    /// Its centre's height above the bottom plate, cm.
    pub height: Vec<f64>,
    /// The bed's surface above the bottom plate, cm: the [`SURFACE_QUANTILE`] of the other
    /// disks' tops.
    pub surface: Vec<f64>,
    /// The first snapshot's cycle at which the intruder's top reached the surface, if it did.
    pub surfaced: Option<f64>,
}

/// An intruder is the largest disk when its radius is at least this many times the largest of
/// the others'.
pub const INTRUDER_RATIO: f64 = 2.0;

/// The quantile of the other disks' tops that stands for the bed's surface: the height below
/// which 90 % of them lie, about a diameter below the highest disks in the paper's beds, and
/// not moved by the few thrown above the rest.
pub const SURFACE_QUANTILE: f64 = 0.9;

/// The intruder among disks of radii `radius` (cm), if any ([`INTRUDER_RATIO`]).
pub fn intruder_of(radius: &[f64]) -> Option<usize> {
    let (big, &a) = radius
        .iter()
        .enumerate()
        .max_by(|p, q| p.1.total_cmp(q.1))?;
    let next = radius
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != big)
        .map(|(_, &r)| r)
        .fold(0.0, f64::max);
    (next > 0.0 && a >= INTRUDER_RATIO * next).then_some(big)
}

/// Follow the intruder of `f`'s snapshots (drive frequency `frequency`, Hz): `None` without
/// one. Surfaced: its top at or above the surface.
pub fn follow(f: &FrameFile, frequency: f64) -> Result<Option<Intruder>, String> {
    let radius = &f.disks.radius;
    let Some(big) = intruder_of(radius).filter(|_| !f.is_empty()) else {
        return Ok(None);
    };
    let a = radius[big];
    let mut out = Intruder {
        index: big,
        radius: a,
        cycles: Vec::with_capacity(f.len()),
        height: Vec::with_capacity(f.len()),
        surface: Vec::with_capacity(f.len()),
        surfaced: None,
    };
    for k in 0..f.len() {
        let fr = f.frame(k)?;
        let mut tops: Vec<f64> = (0..radius.len())
            .filter(|&i| i != big)
            .map(|i| fr.y[i] + radius[i] - fr.bottom)
            .collect();
        tops.sort_by(f64::total_cmp);
        let q = ((tops.len() - 1) as f64 * SURFACE_QUANTILE).round() as usize;
        let (h, s, c) = (fr.y[big] - fr.bottom, tops[q], fr.time * frequency);
        if out.surfaced.is_none() && h + a >= s {
            out.surfaced = Some(c);
        }
        out.cycles.push(c);
        out.height.push(h);
        out.surface.push(s);
    }
    Ok(Some(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_intruder_is_a_disk_twice_the_largest_other() {
        assert_eq!(intruder_of(&[0.1, 0.4, 0.15, 0.12]), Some(1));
        assert_eq!(intruder_of(&[0.1, 0.25, 0.15]), None);
        assert_eq!(intruder_of(&[0.1]), None);
    }
}
