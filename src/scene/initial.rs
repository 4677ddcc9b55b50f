//! A particle state as CSV text: the initial state a scene can start from (`particles.initial`)
//! and the final state a run can write (`output.final_state`), in the same columns, so that runs
//! chain (relax once, branch many) and a state can be handed to or taken from a peer code.
//!
//! The format: `#` lines are comments (anywhere), blank lines are skipped, the first other line
//! is a header naming the columns, then one row per disk. Columns `x,y,radius` (cm) are required,
//! `vx,vy` (cm/s) and `omega` (rad/s) optional (0 when absent), in any order; no other column is
//! accepted. Values are written with the shortest decimal form that reads back to the same bits.

/// The columns, in the order [`to_csv`] writes them, and whether a file must give them.
pub const COLUMNS: [(&str, bool); 6] = [
    ("x", true),
    ("y", true),
    ("radius", true),
    ("vx", false),
    ("vy", false),
    ("omega", false),
];

/// A state read from CSV: one entry per disk in each vector.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct State {
    /// Centre x, cm.
    pub x: Vec<f64>,
    /// Centre y, cm (above the bottom plate's rest position y = 0).
    pub y: Vec<f64>,
    /// Radius, cm.
    pub radius: Vec<f64>,
    /// Velocity x, cm/s.
    pub vx: Vec<f64>,
    /// Velocity y, cm/s.
    pub vy: Vec<f64>,
    /// Angular velocity, rad/s (counter-clockwise positive).
    pub omega: Vec<f64>,
    /// The line of the text each disk was read from (1-based), for messages.
    pub line: Vec<usize>,
}

/// Why a CSV state was refused: the line (1-based; 0 = the file as a whole), the column (empty
/// if none) and the reason.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvError {
    /// Line of the text, 1-based (0: the whole file).
    pub line: usize,
    /// Column name, if one is at fault.
    pub column: String,
    /// What is wrong.
    pub reason: String,
}

impl std::fmt::Display for CsvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.line, self.column.is_empty()) {
            (0, _) => write!(f, "{}", self.reason),
            (l, true) => write!(f, "line {l}: {}", self.reason),
            (l, false) => write!(f, "line {l}, column {}: {}", self.column, self.reason),
        }
    }
}

impl State {
    /// Number of disks.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True without disks.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Read CSV text (see the module's format). Every value must be a finite number, every radius
    /// positive; at least one disk.
    pub fn parse(text: &str) -> Result<State, CsvError> {
        let err = |line: usize, column: &str, reason: String| CsvError {
            line,
            column: column.into(),
            reason,
        };
        let mut rows = text
            .lines()
            .enumerate()
            .map(|(k, l)| (k + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let (hline, header) = rows.next().ok_or_else(|| {
            err(
                0,
                "",
                "no header line (expected x,y,radius[,vx,vy,omega])".into(),
            )
        })?;
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        // Where each known column sits in a row.
        let mut at = [None; 6];
        for (k, name) in names.iter().enumerate() {
            let Some(c) = COLUMNS.iter().position(|(n, _)| n == name) else {
                return Err(err(
                    hline,
                    name,
                    "unknown column (expected x, y, radius and optionally vx, vy, omega)".into(),
                ));
            };
            if at[c].is_some() {
                return Err(err(hline, name, "column given twice".into()));
            }
            at[c] = Some(k);
        }
        for (c, (name, required)) in COLUMNS.iter().enumerate() {
            if *required && at[c].is_none() {
                return Err(err(hline, name, "required column is missing".into()));
            }
        }
        let mut s = State::default();
        for (line, row) in rows {
            let cells: Vec<&str> = row.split(',').map(str::trim).collect();
            if cells.len() != names.len() {
                return Err(err(
                    line,
                    "",
                    format!(
                        "{} values, the header names {} columns",
                        cells.len(),
                        names.len()
                    ),
                ));
            }
            let mut v = [0.0; 6];
            for (c, (name, _)) in COLUMNS.iter().enumerate() {
                let Some(k) = at[c] else { continue };
                let x: f64 = cells[k]
                    .parse()
                    .map_err(|_| err(line, name, format!("{:?} is not a number", cells[k])))?;
                if !x.is_finite() {
                    return Err(err(line, name, format!("{x} is not a finite number")));
                }
                v[c] = x;
            }
            if v[2] <= 0.0 {
                return Err(err(line, "radius", format!("{} must be > 0", v[2])));
            }
            for (vec, x) in [
                &mut s.x,
                &mut s.y,
                &mut s.radius,
                &mut s.vx,
                &mut s.vy,
                &mut s.omega,
            ]
            .into_iter()
            .zip(v)
            {
                vec.push(x);
            }
            s.line.push(line);
        }
        if s.is_empty() {
            return Err(err(0, "", "no disks after the header".into()));
        }
        Ok(s)
    }

    /// The first pair of disks (i < j) whose overlap exceeds `max_overlap` of the smaller radius,
    /// in a box of width `width` (cm), periodic in x unless `walls`, with the ratio. A cell
    /// grid: O(N).
    pub fn worst_overlap_beyond(
        &self,
        width: f64,
        walls: bool,
        max_overlap: f64,
    ) -> Option<(usize, usize, f64)> {
        // Between walls no pair overlaps across the box: the period is infinite.
        let period = if walls { f64::INFINITY } else { width };
        let n = self.len();
        let a_max = self.radius.iter().cloned().fold(0.0, f64::max);
        let cell = 2.0 * a_max;
        let nx = ((width / cell).floor() as usize).max(1);
        let y_lo = self.y.iter().cloned().fold(f64::INFINITY, f64::min);
        let y_hi = self.y.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let ny = (((y_hi - y_lo) / cell).floor() as usize) + 1;
        let cw = width / nx as f64;
        let cell_of = |i: usize| {
            (
                ((self.x[i] / cw) as usize).min(nx - 1),
                (((self.y[i] - y_lo) / cell) as usize).min(ny - 1),
            )
        };
        let mut grid: std::collections::HashMap<(usize, usize), Vec<usize>> = Default::default();
        for i in 0..n {
            grid.entry(cell_of(i)).or_default().push(i);
        }
        let mut found: Option<(usize, usize, f64)> = None;
        for i in 0..n {
            let (cx, cy) = cell_of(i);
            for oy in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                let mut cols = vec![(cx + nx - 1) % nx, cx, (cx + 1) % nx];
                cols.sort_unstable();
                cols.dedup();
                for ox in cols {
                    for &j in grid.get(&(ox, oy)).map_or(&[][..], |v| &v[..]) {
                        if j <= i {
                            continue;
                        }
                        let mut dx = self.x[i] - self.x[j];
                        if dx > 0.5 * period {
                            dx -= width;
                        } else if dx < -0.5 * period {
                            dx += width;
                        }
                        let dy = self.y[i] - self.y[j];
                        let d = (dx * dx + dy * dy).sqrt();
                        let ratio = (self.radius[i] + self.radius[j] - d)
                            / self.radius[i].min(self.radius[j]);
                        if ratio > max_overlap && found.is_none_or(|f| (i, j) < (f.0, f.1)) {
                            found = Some((i, j, ratio));
                        }
                    }
                }
            }
        }
        found
    }

    /// A fingerprint of the values (their bits, in order), for checkpoints.
    pub fn bits(&self) -> impl Iterator<Item = u64> + '_ {
        [
            &self.x,
            &self.y,
            &self.radius,
            &self.vx,
            &self.vy,
            &self.omega,
        ]
        .into_iter()
        .flat_map(|v| v.iter().map(|x| x.to_bits()))
    }
}

/// CSV text of a state in the columns of [`COLUMNS`], with a comment line `comment` (if not
/// empty) before the header.
pub fn to_csv(s: &State, comment: &str) -> String {
    let mut out = String::new();
    for l in comment.lines() {
        out.push_str("# ");
        out.push_str(l);
        out.push('\n');
    }
    out.push_str("x,y,radius,vx,vy,omega\n");
    for i in 0..s.len() {
        // `{}` of an f64 is the shortest decimal that parses back to the same value.
        out.push_str(&format!(
            "{},{},{},{},{},{}\n",
            s.x[i], s.y[i], s.radius[i], s.vx[i], s.vy[i], s.omega[i]
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Comments and blank lines anywhere, columns in any order, the optional ones absent: read
    /// as written; the text written back reads to the same bits.
    #[test]
    fn reads_what_it_writes() {
        let text = "# two disks\n\nradius, y ,x\n0.1,0.5,0.25\n# between\n0.08,0.3,0.75\n";
        let s = State::parse(text).unwrap();
        assert_eq!(s.x, [0.25, 0.75]);
        assert_eq!(s.y, [0.5, 0.3]);
        assert_eq!(s.radius, [0.1, 0.08]);
        assert_eq!(s.vx, [0.0, 0.0]);
        assert_eq!(s.line, [4, 6]);
        let mut t = s.clone();
        t.vx = vec![0.1 + 0.2, -1e-300];
        t.omega = vec![std::f64::consts::PI, 5e-324];
        let back = State::parse(&to_csv(&t, "final state\nof a run")).unwrap();
        assert!(back.bits().eq(t.bits()), "the round trip changed a value");
    }

    /// Each fault is named by line and column.
    #[test]
    fn refusals_name_line_and_column() {
        let cases = [
            ("x,y\n1,2\n", 1, "radius", "missing"),
            ("x,y,radius,z\n1,2,3,4\n", 1, "z", "unknown column"),
            ("x,y,radius\n1,2,nan\n", 2, "radius", "finite"),
            ("x,y,radius\n1,2,abc\n", 2, "radius", "not a number"),
            ("x,y,radius\n1,2,-0.1\n", 2, "radius", "> 0"),
            ("x,y,radius\n1,2\n", 2, "", "2 values"),
            ("# only\n", 0, "", "no header"),
            ("x,y,radius\n", 0, "", "no disks"),
            ("x,x,y,radius\n", 1, "x", "twice"),
        ];
        for (text, line, column, reason) in cases {
            let e = State::parse(text).unwrap_err();
            assert_eq!((e.line, e.column.as_str()), (line, column), "{text:?}: {e}");
            assert!(e.reason.contains(reason), "{text:?}: {e}");
        }
    }

    /// Overlaps: a pair across the periodic edge is found with its ratio; touching disks are not.
    #[test]
    fn overlaps_beyond_the_limit_are_found_across_the_edge() {
        let s = State {
            x: vec![0.05, 0.5, 0.97, 0.7],
            y: vec![0.1, 0.1, 0.1, 0.1],
            radius: vec![0.05, 0.1, 0.05, 0.1],
            ..Default::default()
        };
        // 0 and 2: 0.08 apart across x = 0 ≡ 1, overlap 0.02 = 0.4 of 0.05. 1 and 3 just touch.
        let (i, j, r) = s.worst_overlap_beyond(1.0, false, 0.3).expect("found");
        assert_eq!((i, j), (0, 2));
        assert!((r - 0.4).abs() < 1e-9, "{r}");
        assert!(s.worst_overlap_beyond(1.0, false, 0.5).is_none());
    }
}
