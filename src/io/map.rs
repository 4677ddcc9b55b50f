//! A phase-averaged field as a run file stores it: values on a `[phase, y]` grid with its edges.

/// A phase-averaged field on a `[phase, y]` grid (paper Fig. 4).
#[derive(Debug, Clone, PartialEq)]
pub struct Map {
    /// Phase bin edges, rad.
    pub phase_edges: Vec<f64>,
    /// Height bin edges, cm.
    pub y_edges: Vec<f64>,
    /// Values, row-major `[phase][y]` (NaN where no particle was seen), units of the field.
    pub values: Vec<f64>,
}

impl Map {
    /// Number of phase bins.
    pub fn phase_bins(&self) -> usize {
        self.phase_edges.len() - 1
    }

    /// Number of height bins.
    pub fn y_bins(&self) -> usize {
        self.y_edges.len() - 1
    }

    /// Value at phase bin `p`, height bin `y`.
    pub fn get(&self, p: usize, y: usize) -> f64 {
        self.values[p * self.y_bins() + y]
    }

    /// Height bin centres, cm.
    pub fn y_centers(&self) -> Vec<f64> {
        centers(&self.y_edges)
    }

    /// Phase bin centres, rad.
    pub fn phase_centers(&self) -> Vec<f64> {
        centers(&self.phase_edges)
    }

    /// Mean over the phase bins of each height bin (NaN cells skipped; NaN if all are).
    pub fn time_mean(&self) -> Vec<f64> {
        (0..self.y_bins())
            .map(|y| {
                let v: Vec<f64> = (0..self.phase_bins())
                    .map(|p| self.get(p, y))
                    .filter(|v| v.is_finite())
                    .collect();
                if v.is_empty() {
                    f64::NAN
                } else {
                    v.iter().sum::<f64>() / v.len() as f64
                }
            })
            .collect()
    }

    /// Smallest and largest finite value, (NaN, NaN) if none.
    pub fn range(&self) -> (f64, f64) {
        self.values
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::NAN, f64::NAN), |(lo, hi), &v| {
                (if lo <= v { lo } else { v }, if hi >= v { hi } else { v })
            })
    }
}

/// Bin centres of the bin edges `edges`.
pub fn centers(edges: &[f64]) -> Vec<f64> {
    edges.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect()
}
