//! The time-mean flow between sidewalls (`/fields/flow_*`, docs/physics.md §20): the convection
//! rolls' strength as the mean vertical velocity along the walls and in the middle.

use crate::io::runfile::FlowMaps;

/// Width of each band the roll strength averages over, as a fraction of the box width: the
/// outer eighth at each wall and the middle quarter.
pub const BAND: f64 = 0.125;

/// The rolls of a time-mean flow, cm/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rolls {
    /// Mass-weighted mean v_y of the cells within `BAND` W of either wall, cm/s (< 0: the bed
    /// goes down along the walls).
    pub walls: f64,
    /// Mass-weighted mean v_y of the cells within `BAND` W of the middle, cm/s.
    pub middle: f64,
    /// Roll speed (middle − walls) / 2, cm/s: > 0 for rolls up in the middle and down at the
    /// walls, as in the experiments (Knight, Jaeger & Nagel 1993).
    pub speed: f64,
}

/// The rolls of `flow`; `None` when a band saw no disk.
pub fn rolls(flow: &FlowMaps) -> Option<Rolls> {
    let nx = flow.x_edges.len().checked_sub(1)?;
    let w = flow.x_edges[nx] - flow.x_edges[0];
    let band_mean = |inside: &dyn Fn(f64) -> bool| {
        let (mut mv, mut m) = (0.0, 0.0);
        for (c, (&v, &mass)) in flow.v_y.iter().zip(&flow.mass).enumerate() {
            let x = 0.5 * (flow.x_edges[c % nx] + flow.x_edges[c % nx + 1]);
            if inside(x) && mass > 0.0 && v.is_finite() {
                mv += mass * v;
                m += mass;
            }
        }
        (m > 0.0).then(|| mv / m)
    };
    let x0 = flow.x_edges[0];
    let walls = band_mean(&|x| x - x0 < BAND * w || x0 + w - x < BAND * w)?;
    let middle = band_mean(&|x| (x - x0 - 0.5 * w).abs() < BAND * w)?;
    Some(Rolls {
        walls,
        middle,
        speed: 0.5 * (middle - walls),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A made-up pair of rolls, v_y = −U cos(2π x/W) on uniform mass: the bands' means are the
    /// cosine's averages over them, U sin(2πB)/(2πB) in the middle (and minus it at the walls).
    #[test]
    fn a_cosine_flow_gives_its_band_averages() {
        let (nx, ny, w, u) = (64, 4, 4.0, 1.5);
        let x_edges: Vec<f64> = (0..=nx).map(|k| w * k as f64 / nx as f64).collect();
        let mut v_y = Vec::new();
        for _ in 0..ny {
            for c in 0..nx {
                let x = 0.5 * (x_edges[c] + x_edges[c + 1]);
                v_y.push(-u * (std::f64::consts::TAU * x / w).cos());
            }
        }
        let flow = FlowMaps {
            y_edges: (0..=ny).map(|k| k as f64).collect(),
            x_edges,
            v_x: vec![0.0; nx * ny],
            v_y,
            mass: vec![1.0; nx * ny],
        };
        let r = rolls(&flow).unwrap();
        let t = std::f64::consts::TAU * BAND;
        let want = u * t.sin() / t;
        // (The midpoint sums of 8 cells per band: within 0.3 % of the integral.)
        assert!((r.middle - want).abs() < 3e-3 * want, "{r:?} vs {want}");
        assert!((r.walls + want).abs() < 3e-3 * want, "{r:?}");
        assert!((r.speed - want).abs() < 3e-3 * want);
        // Without a disk in a band: no answer.
        let empty = FlowMaps {
            mass: vec![0.0; nx * ny],
            ..flow
        };
        assert!(rolls(&empty).is_none());
    }
}
