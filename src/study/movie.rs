//! Pictures of the bed from a run file's snapshots: `grainbox movie` (GIF, or MP4 through
//! `ffmpeg`) and the packing figure of `grainbox plot` (docs/output.md "Seeing the bed").
//!
//! The view is what a camera beside a real vibrated bed records: fixed in the lab frame, so the
//! bottom plate is seen moving; the disks drawn to scale (one pixel scale for x and y) with a
//! thin outline so that touching disks stay distinct; the periodic wrap shown as a band one and
//! a half mean diameters wide on each side where the periodic images of the disks appear faded
//! beyond dashed lines at x = 0 and x = W; the top plate drawn when it is near the bed, otherwise
//! its height named in the header. The colour scale is fixed over the whole film (0 to the 99th
//! percentile over the frames, symmetric for spin) so that colours compare between frames.

use std::io::Write as _;
use std::path::Path;

use image::ImageEncoder as _;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;

use crate::io::frames::FrameFile;
use crate::io::publish;
use crate::run::snapshot::{Disks, Frame};
use crate::study::figures::{colour_bar, register_font, Figure};

/// What the disks' colour shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Colour {
    /// |v|, cm/s.
    Speed,
    /// ω, rad/s (counter-clockwise positive), on a diverging scale.
    Spin,
    /// The disk's share of the granular temperature, |v − u|² with u the mass-weighted mean
    /// velocity of its horizontal strip one mean diameter high (the fields' T, docs/physics.md),
    /// cm²/s².
    Temperature,
    /// One colour for every disk.
    None,
}

impl std::str::FromStr for Colour {
    type Err = String;
    fn from_str(s: &str) -> Result<Colour, String> {
        match s {
            "speed" => Ok(Colour::Speed),
            "spin" => Ok(Colour::Spin),
            "temperature" => Ok(Colour::Temperature),
            "none" => Ok(Colour::None),
            _ => Err(format!("{s:?}: expected speed, spin, temperature or none")),
        }
    }
}

/// The colour of every disk with [`Colour::None`] (sand).
pub const SAND: RGBColor = RGBColor(214, 170, 92);
/// The plates' colour.
pub const PLATE: RGBColor = RGBColor(70, 70, 78);
/// The box's background.
const BACKGROUND: RGBColor = RGBColor(246, 246, 242);

impl Colour {
    /// The quantity with its unit, for the colour bar.
    pub fn quantity(self) -> &'static str {
        match self {
            Colour::Speed => "speed |v| (cm/s)",
            Colour::Spin => "spin ω (rad/s)",
            Colour::Temperature => "|v − u|² (cm²/s²)",
            Colour::None => "",
        }
    }

    /// The quantity of every disk of `fr`, in the frame's order.
    pub fn values(self, fr: &Frame, disks: &Disks) -> Vec<f64> {
        let n = fr.len();
        match self {
            Colour::Speed => (0..n).map(|i| fr.vx[i].hypot(fr.vy[i])).collect(),
            Colour::Spin => fr.omega.clone(),
            Colour::None => vec![0.0; n],
            Colour::Temperature => {
                let mean_d = 2.0 * disks.radius.iter().sum::<f64>() / n.max(1) as f64;
                let strip = |i: usize| (fr.y[i] / mean_d).floor() as i64;
                let mut u: std::collections::HashMap<i64, (f64, f64, f64)> = Default::default();
                for i in 0..n {
                    let e = u.entry(strip(i)).or_default();
                    let m = disks.mass[i];
                    e.0 += m;
                    e.1 += m * fr.vx[i];
                    e.2 += m * fr.vy[i];
                }
                (0..n)
                    .map(|i| {
                        let (m, px, py) = u[&strip(i)];
                        (fr.vx[i] - px / m).powi(2) + (fr.vy[i] - py / m).powi(2)
                    })
                    .collect()
            }
        }
    }
}

/// A colour scale fixed over a film.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale {
    /// What it shows.
    pub colour: Colour,
    /// The value at the scale's low end (values below are drawn at it).
    pub lo: f64,
    /// The value at the high end (values above are drawn at it).
    pub hi: f64,
}

impl Scale {
    /// From 0 (−m for spin) to the 99th percentile m of the quantity's magnitude over `frames`.
    pub fn over(colour: Colour, frames: &[Frame], disks: &Disks) -> Scale {
        let mut v: Vec<f64> = frames
            .iter()
            .flat_map(|f| colour.values(f, disks))
            .map(f64::abs)
            .filter(|x| x.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        let m = v
            .get((v.len() * 99) / 100)
            .or(v.last())
            .copied()
            .unwrap_or(0.0);
        let m = if m > 0.0 { m } else { 1.0 };
        match colour {
            Colour::Spin => Scale {
                colour,
                lo: -m,
                hi: m,
            },
            _ => Scale {
                colour,
                lo: 0.0,
                hi: m,
            },
        }
    }

    /// The colour of value `v`.
    pub fn rgb(&self, v: f64) -> RGBColor {
        let t = ((v - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0);
        let t = if t.is_finite() { t } else { 0.0 };
        match self.colour {
            Colour::None => SAND,
            Colour::Spin => {
                // Blue through light grey to red: the sign of the spin reads at a glance.
                let (a, m, b) = (
                    [59.0, 76.0, 192.0],
                    [221.0, 221.0, 221.0],
                    [180.0, 4.0, 38.0],
                );
                let (p, q, s) = if t < 0.5 {
                    (a, m, 2.0 * t)
                } else {
                    (m, b, 2.0 * t - 1.0)
                };
                let c = |k: usize| (p[k] + (q[k] - p[k]) * s).round() as u8;
                RGBColor(c(0), c(1), c(2))
            }
            _ => ViridisRGB::get_color_normalized(t, 0.0, 1.0),
        }
    }
}

/// Where everything sits in a picture: pixel sizes and the view in cm, the same for every frame
/// of a film.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Image size, pixels (both even, as video encoders need).
    pub size: (u32, u32),
    /// The view's pixel rectangle: left, top, right, bottom (right and bottom exclusive).
    pub plot: (i32, i32, i32, i32),
    /// The view's x range, cm (the box is [0, W], the rest shows periodic images).
    pub x: (f64, f64),
    /// The view's y range, cm (lab frame).
    pub y: (f64, f64),
    /// Pixels per cm, in x and in y.
    pub scale: f64,
    /// Box width W, cm.
    pub width: f64,
    /// Plate separation H, cm.
    pub height: f64,
    /// Drawn thickness of the plates, cm.
    pub plate: f64,
    /// Whether the top plate is in the view.
    pub lid_in_view: bool,
    /// Width of the colour bar's strip at the right, pixels (none for [`Colour::None`]).
    pub bar: u32,
    /// Sidewalls at x = 0 and W: drawn as walls, no periodic images (set by the caller).
    pub walls: bool,
}

const LEFT: i32 = 92;
const TOP: i32 = 64;
const BOTTOM: i32 = 56;
const GAP: i32 = 16;

impl Layout {
    /// The view holding every disk of `frames` and the plates' whole travel, at most `max` pixels
    /// for the view itself (width, height).
    pub fn new(
        width: f64,
        height: f64,
        disks: &Disks,
        frames: &[Frame],
        colour: Colour,
        max: (u32, u32),
    ) -> Layout {
        let n = disks.radius.len().max(1);
        let d = 2.0 * disks.radius.iter().sum::<f64>() / n as f64;
        let d = if d > 0.0 { d } else { 0.01 * width };
        let band = (1.5 * d).min(0.25 * width);
        let plate = 0.6 * d;
        let bottoms = || frames.iter().map(|f| f.bottom);
        let low = bottoms().fold(f64::INFINITY, f64::min);
        let high_plate = bottoms().fold(f64::NEG_INFINITY, f64::max);
        let top_bed = frames
            .iter()
            .flat_map(|f| f.y.iter().zip(&disks.radius).map(|(y, r)| y + r))
            .fold(high_plate, f64::max);
        let low = if low.is_finite() { low } else { 0.0 };
        let y0 = low - plate - 0.3 * d;
        let mut y1 = top_bed.max(low) + 2.0 * d;
        let lid_top = high_plate.max(low) + height + plate + 0.3 * d;
        let lid_in_view = lid_top <= y0 + 1.5 * (y1 - y0);
        if lid_in_view {
            y1 = lid_top;
        }
        let (vw, vh) = (width + 2.0 * band, y1 - y0);
        let scale = (max.0 as f64 / vw).min(max.1 as f64 / vh);
        let (pw, ph) = ((vw * scale).round() as i32, (vh * scale).round() as i32);
        let bar = if colour == Colour::None { 0 } else { 150 };
        let even = |v: i32| v + (v & 1);
        let size = (
            even(LEFT + pw + GAP + bar as i32) as u32,
            even(TOP + ph + BOTTOM) as u32,
        );
        Layout {
            size,
            plot: (LEFT, TOP, LEFT + pw, TOP + ph),
            x: (-band, width + band),
            y: (y0, y0 + ph as f64 / scale),
            scale,
            width,
            height,
            plate,
            lid_in_view,
            bar,
            walls: false,
        }
    }

    /// The pixel coordinates (continuous: pixel (i, j) covers [i, i + 1) × [j, j + 1)) of the
    /// point (x, y) cm.
    pub fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.plot.0 as f64 + (x - self.x.0) * self.scale,
            self.plot.3 as f64 - (y - self.y.0) * self.scale,
        )
    }
}

/// An RGB picture, row-major, 3 bytes a pixel.
pub struct Picture {
    /// Width and height, pixels.
    pub size: (u32, u32),
    /// The pixels.
    pub rgb: Vec<u8>,
}

impl Picture {
    /// The colour of pixel (i, j).
    pub fn pixel(&self, i: u32, j: u32) -> [u8; 3] {
        let k = 3 * (j as usize * self.size.0 as usize + i as usize);
        [self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]]
    }
}

fn gerr(e: impl std::fmt::Display) -> String {
    format!("cannot draw a frame: {e}")
}

fn put(rgb: &mut [u8], w: u32, i: i32, j: i32, c: RGBColor) {
    let k = 3 * (j as usize * w as usize + i as usize);
    rgb[k] = c.0;
    rgb[k + 1] = c.1;
    rgb[k + 2] = c.2;
}

fn darker(c: RGBColor) -> RGBColor {
    let f = |v: u8| (v as f64 * 0.45) as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// Fill the pixels whose centres lie in the disk at (x, y) cm of radius r cm, the outer pixel
/// ring darker when the disk is large enough to show it.
fn disk(rgb: &mut [u8], l: &Layout, x: f64, y: f64, r: f64, c: RGBColor) {
    let (cx, cy) = l.to_px(x, y);
    let rp = r * l.scale;
    // Below 4 px of radius an outline would leave little fill: none.
    let inner = if rp >= 4.0 {
        (rp - 1.0).powi(2)
    } else {
        f64::INFINITY
    };
    let (x0, y0, x1, y1) = l.plot;
    let i0 = ((cx - rp).floor() as i32).max(x0);
    let i1 = ((cx + rp).ceil() as i32).min(x1 - 1);
    let j0 = ((cy - rp).floor() as i32).max(y0);
    let j1 = ((cy + rp).ceil() as i32).min(y1 - 1);
    let outline = darker(c);
    for j in j0..=j1 {
        for i in i0..=i1 {
            let d2 = (i as f64 + 0.5 - cx).powi(2) + (j as f64 + 0.5 - cy).powi(2);
            if d2 <= rp * rp {
                put(rgb, l.size.0, i, j, if d2 >= inner { outline } else { c });
            }
        }
    }
}

/// Fill the view's pixels between heights `a` < `b` cm.
fn band(rgb: &mut [u8], l: &Layout, a: f64, b: f64, c: RGBColor) {
    let (x0, y0, x1, y1) = l.plot;
    let j0 = (l.to_px(0.0, b).1.round() as i32).max(y0);
    let j1 = (l.to_px(0.0, a).1.round() as i32).min(y1);
    for j in j0..j1 {
        for i in x0..x1 {
            put(rgb, l.size.0, i, j, c);
        }
    }
}

/// Draw one frame: the box, the plates, the disks coloured by `scale`, the header (`title`, then
/// time and drive phase unless `title` replaces them) and the colour bar.
pub fn render(
    l: &Layout,
    disks: &Disks,
    fr: &Frame,
    scale: &Scale,
    title: Option<&str>,
) -> Result<Picture, String> {
    register_font()?;
    let (w, h) = l.size;
    let mut rgb = vec![255u8; 3 * w as usize * h as usize];
    let (x0, y0, x1, y1) = l.plot;
    band(&mut rgb, l, l.y.0, l.y.1, BACKGROUND);
    band(&mut rgb, l, fr.bottom - l.plate, fr.bottom, PLATE);
    let top = fr.bottom + l.height;
    if l.lid_in_view {
        band(&mut rgb, l, top, top + l.plate, PLATE);
    }
    let values = scale.colour.values(fr, disks);
    for (i, v) in values.iter().enumerate() {
        let r = disks.radius[i];
        let c = scale.rgb(*v);
        let shifts: &[f64] = if l.walls {
            &[0.0]
        } else {
            &[-l.width, 0.0, l.width]
        };
        for &shift in shifts {
            let x = fr.x[i] + shift;
            if x + r >= l.x.0 && x - r <= l.x.1 {
                disk(&mut rgb, l, x, fr.y[i], r, c);
            }
        }
    }
    // The periodic images beyond the box, faded, and the box's edges dashed.
    let (e0, e1) = (
        l.to_px(0.0, 0.0).0.round() as i32,
        l.to_px(l.width, 0.0).0.round() as i32,
    );
    for j in y0..y1 {
        for i in (x0..e0).chain(e1..x1) {
            if l.walls {
                // Beyond a sidewall: the wall itself.
                put(&mut rgb, w, i, j, PLATE);
                continue;
            }
            let k = 3 * (j as usize * w as usize + i as usize);
            for v in &mut rgb[k..k + 3] {
                *v = ((*v as u16 + 2 * 255) / 3) as u8;
            }
        }
        if (j - y0) % 10 < 6 {
            for i in [e0, e1 - 1] {
                if (x0..x1).contains(&i) {
                    put(&mut rgb, w, i, j, RGBColor(120, 120, 120));
                }
            }
        }
    }
    {
        let root = BitMapBackend::with_buffer(&mut rgb, l.size).into_drawing_area();
        let (main, bar) = root.split_horizontally(x1 + GAP);
        let mut chart = ChartBuilder::on(&main)
            .margin_top(TOP as u32)
            .margin_right(GAP as u32)
            .margin_left(10)
            .x_label_area_size(BOTTOM as u32)
            .y_label_area_size(LEFT as u32 - 10)
            .build_cartesian_2d(l.x.0..l.x.1, l.y.0..l.y.1)
            .map_err(gerr)?;
        let (px, py) = chart.plotting_area().get_pixel_range();
        if (px.start, py.start, px.end, py.end) != (x0, y0, x1, y1) {
            return Err(gerr(format!(
                "view at {:?}, expected {:?}",
                (px, py),
                l.plot
            )));
        }
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x (cm)")
            .y_desc("height y (cm)")
            .axis_desc_style(("sans-serif", 15))
            .label_style(("sans-serif", 12))
            .x_labels(4)
            .draw()
            .map_err(gerr)?;
        let head = ("sans-serif", 15).into_font().color(&BLACK);
        let line1 = title.map(str::to_string).unwrap_or_else(|| {
            format!("t = {:.4} s   drive phase φ = {:.2} rad", fr.time, fr.phase)
        });
        let line2 = if l.lid_in_view {
            format!(
                "W = {} cm, {}",
                l.width,
                if l.walls {
                    "between sidewalls"
                } else {
                    "periodic in x"
                }
            )
        } else {
            format!("top plate {} cm higher, off view", l.height)
        };
        main.draw_text(&line1, &head, (8, 8)).map_err(gerr)?;
        main.draw_text(
            &line2,
            &("sans-serif", 13).into_font().color(&BLACK),
            (8, 32),
        )
        .map_err(gerr)?;
        if scale.colour != Colour::None {
            colour_bar(
                &bar,
                scale.lo,
                scale.hi,
                scale.colour.quantity(),
                Path::new("frame"),
                &|v| scale.rgb(v),
            )?;
        }
        root.present().map_err(gerr)?;
    }
    Ok(Picture { size: l.size, rgb })
}

/// Frames to fix a film's scale and view from: all of them up to 200, else 200 spread evenly.
fn sample(f: &FrameFile, which: &[usize]) -> Result<Vec<Frame>, String> {
    let step = which.len().div_ceil(200).max(1);
    which.iter().step_by(step).map(|&k| f.frame(k)).collect()
}

/// How a film is made.
#[derive(Debug, Clone, PartialEq)]
pub struct Film {
    /// What the colour shows.
    pub colour: Colour,
    /// Frames per second of the film.
    pub fps: f64,
    /// The frames (indices into the file's snapshots).
    pub frames: Vec<usize>,
    /// At most this many pixels for the view (width, height).
    pub max: (u32, u32),
}

/// What a written film holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// Frames written.
    pub frames: usize,
    /// Image size, pixels.
    pub size: (u32, u32),
    /// Simulated seconds per second of film at the median interval between frames (0 for one
    /// frame).
    pub simulated_per_second: f64,
}

/// The encoder a film's file name asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Container {
    /// Animated GIF, encoded here.
    Gif,
    /// H.264 in MP4, encoded by `ffmpeg`.
    Mp4,
}

impl Container {
    /// From the output's extension (`.gif`, `.mp4`).
    pub fn of(path: &Path) -> Result<Container, String> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
        {
            Some(e) if e == "gif" => Ok(Container::Gif),
            Some(e) if e == "mp4" => Ok(Container::Mp4),
            _ => Err(format!(
                "--out {}: expected a file name ending in .gif or .mp4",
                path.display()
            )),
        }
    }
}

/// Whether `ffmpeg` can be started.
pub fn have_ffmpeg() -> bool {
    std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Film `f` into `out` (`.gif` or `.mp4`), whole or not at all (a temporary `<out>.part`,
/// renamed when complete); `progress(done, total)` after each frame.
pub fn film(
    f: &FrameFile,
    film: &Film,
    out: &Path,
    mut progress: impl FnMut(usize, usize),
) -> Result<Written, String> {
    let container = Container::of(out)?;
    if film.frames.is_empty() {
        return Err(format!("{}: no frames selected", f.path.display()));
    }
    if !(film.fps > 0.0 && film.fps <= 100.0) {
        return Err(format!(
            "--fps {}: expected a rate in (0, 100] frames/s",
            film.fps
        ));
    }
    if container == Container::Mp4 && !have_ffmpeg() {
        return Err(format!(
            "{}: an MP4 needs ffmpeg, which is not installed (Debian: apt-get install ffmpeg); \
             a .gif needs nothing",
            out.display()
        ));
    }
    let sampled = sample(f, &film.frames)?;
    let layout = Layout {
        walls: f.sidewalls,
        ..Layout::new(f.width, f.height, &f.disks, &sampled, film.colour, film.max)
    };
    let scale = Scale::over(film.colour, &sampled, &f.disks);
    publish::ensure_parent(out)?;
    let part = publish::part_path(out);
    let total = film.frames.len();
    let r = (|| -> Result<(), String> {
        let mut enc: Box<dyn Encoder> = match container {
            Container::Gif => Box::new(GifOut::create(&part, film.fps)?),
            Container::Mp4 => Box::new(Mp4Out::spawn(&part, &layout, film.fps)?),
        };
        let mut fed = Ok(());
        for (k, &i) in film.frames.iter().enumerate() {
            fed = f
                .frame(i)
                .and_then(|fr| render(&layout, &f.disks, &fr, &scale, None))
                .and_then(|p| enc.frame(p));
            if fed.is_err() {
                break;
            }
            progress(k + 1, total);
        }
        // Always finished, so that ffmpeg is never left running; its own message, when it failed,
        // says more than the broken pipe the feed saw.
        enc.finish().and(fed)
    })()
    .and_then(|_| publish::publish(&part, out));
    if r.is_err() {
        let _ = std::fs::remove_file(&part);
    }
    r?;
    // The typical interval between frames (the relaxed packing at t = 0 comes before a window
    // that may start much later).
    let mut gaps: Vec<f64> = film
        .frames
        .windows(2)
        .map(|w| (f.index[w[1]].1 - f.index[w[0]].1).abs())
        .collect();
    gaps.sort_by(f64::total_cmp);
    let gap = gaps.get(gaps.len() / 2).copied().unwrap_or(0.0);
    Ok(Written {
        frames: total,
        size: layout.size,
        simulated_per_second: gap * film.fps,
    })
}

/// Where a film's pictures go, one after another.
trait Encoder {
    /// Add the next picture.
    fn frame(&mut self, p: Picture) -> Result<(), String>;
    /// Complete the file.
    fn finish(self: Box<Self>) -> Result<(), String>;
}

/// The GIF's file, shared with its encoder: the encoder cannot hand its writer back, and a
/// buffered writer dropped inside it would lose its last write's error.
#[derive(Clone)]
struct GifFile(std::rc::Rc<std::cell::RefCell<std::io::BufWriter<std::fs::File>>>);

impl std::io::Write for GifFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.borrow_mut().flush()
    }
}

/// An animated GIF, encoded here.
struct GifOut {
    enc: image::codecs::gif::GifEncoder<GifFile>,
    file: GifFile,
    delay: image::Delay,
    part: std::path::PathBuf,
}

impl GifOut {
    fn create(part: &Path, fps: f64) -> Result<GifOut, String> {
        use image::codecs::gif::{GifEncoder, Repeat};
        let at = |e: &dyn std::fmt::Display| format!("{}: {e}", part.display());
        let file = std::fs::File::create(part).map_err(|e| at(&e))?;
        let file = GifFile(std::rc::Rc::new(std::cell::RefCell::new(
            std::io::BufWriter::new(file),
        )));
        let mut enc = GifEncoder::new_with_speed(file.clone(), 10);
        enc.set_repeat(Repeat::Infinite).map_err(|e| at(&e))?;
        Ok(GifOut {
            enc,
            file,
            // GIF delays are whole hundredths of a second.
            delay: image::Delay::from_numer_denom_ms(1000, fps.round().max(1.0) as u32),
            part: part.to_path_buf(),
        })
    }
}

impl Encoder for GifOut {
    fn frame(&mut self, p: Picture) -> Result<(), String> {
        let rgba = image::RgbImage::from_raw(p.size.0, p.size.1, p.rgb)
            .map(|im| image::DynamicImage::ImageRgb8(im).into_rgba8())
            .ok_or("frame buffer of the wrong size")?;
        self.enc
            .encode_frame(image::Frame::from_parts(rgba, 0, 0, self.delay))
            .map_err(|e| format!("{}: {e}", self.part.display()))
    }

    fn finish(self: Box<Self>) -> Result<(), String> {
        let GifOut {
            enc,
            mut file,
            part,
            ..
        } = *self;
        // Dropping the encoder writes the GIF's trailer.
        drop(enc);
        std::io::Write::flush(&mut file).map_err(|e| format!("{}: {e}", part.display()))
    }
}

/// H.264 in MP4 by `ffmpeg`, fed raw RGB frames through a pipe.
struct Mp4Out {
    child: std::process::Child,
    stdin: std::process::ChildStdin,
}

impl Mp4Out {
    fn spawn(part: &Path, l: &Layout, fps: f64) -> Result<Mp4Out, String> {
        use std::process::{Command, Stdio};
        let mut child = Command::new("ffmpeg")
            .args([
                "-y",
                "-loglevel",
                "error",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
            ])
            .args(["-s", &format!("{}x{}", l.size.0, l.size.1)])
            .args(["-r", &fps.to_string(), "-i", "-"])
            .args([
                "-c:v",
                "libx264",
                "-pix_fmt",
                "yuv420p",
                "-movflags",
                "+faststart",
            ])
            .args(["-f", "mp4"])
            .arg(part)
            .stdin(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start ffmpeg: {e}"))?;
        let stdin = child.stdin.take().ok_or("ffmpeg: no input pipe")?;
        Ok(Mp4Out { child, stdin })
    }
}

impl Encoder for Mp4Out {
    fn frame(&mut self, p: Picture) -> Result<(), String> {
        self.stdin
            .write_all(&p.rgb)
            .map_err(|e| format!("ffmpeg: {e}"))
    }

    fn finish(self: Box<Self>) -> Result<(), String> {
        let Mp4Out { child, stdin } = *self;
        drop(stdin);
        let out = child
            .wait_with_output()
            .map_err(|e| format!("ffmpeg: {e}"))?;
        if out.status.success() {
            return Ok(());
        }
        let msg = String::from_utf8_lossy(&out.stderr);
        Err(format!(
            "ffmpeg failed ({}): {}",
            out.status,
            msg.split_whitespace().collect::<Vec<_>>().join(" ")
        ))
    }
}

/// The packing figure of `grainbox plot` (`fig7_packing.png` in `dir`): the relaxed bed at rest
/// (the first frame) beside a frame at the drive phase of maximum expansion (the phase, in
/// twentieths of the cycle, whose frames have the highest mean centre of mass), one view and one
/// speed scale for both. `None` when the file has no snapshots.
pub fn packing_figure(run: &Path, dir: &Path) -> Result<Option<Figure>, String> {
    let f = match FrameFile::open(run) {
        Ok(f) if f.len() >= 2 => f,
        _ => return Ok(None),
    };
    let rest = f.frame(0)?;
    // The phase of maximum expansion: frames binned by drive phase, the bin of highest mean
    // centre of mass, and in it the frame nearest that mean (a typical picture, not an outlier).
    const BINS: usize = 20;
    let mut heights: Vec<(usize, usize, f64)> = Vec::with_capacity(f.len());
    for k in 1..f.len() {
        let bin = ((f.index[k].3 / std::f64::consts::TAU) * BINS as f64).floor() as usize;
        heights.push((k, bin.min(BINS - 1), f.frame(k)?.center_of_mass_y(&f.disks)));
    }
    let mut sums = [(0.0, 0usize); BINS];
    for &(_, b, y) in &heights {
        sums[b].0 += y;
        sums[b].1 += 1;
    }
    let (bin, mean) = (0..BINS)
        .filter(|&b| sums[b].1 > 0)
        .map(|b| (b, sums[b].0 / sums[b].1 as f64))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or_else(|| format!("{}: no frames after the first", run.display()))?;
    let pick = heights
        .iter()
        .filter(|h| h.1 == bin)
        .min_by(|a, b| (a.2 - mean).abs().total_cmp(&(b.2 - mean).abs()))
        .map_or(1, |h| h.0);
    let best = (mean, pick, sums[bin].1);
    let high = f.frame(pick)?;
    let rest_y = rest.center_of_mass_y(&f.disks);
    let both = [rest.clone(), high.clone()];
    let layout = Layout {
        walls: f.sidewalls,
        ..Layout::new(
            f.width,
            f.height,
            &f.disks,
            &both,
            Colour::Speed,
            (420, 760),
        )
    };
    let scale = Scale::over(Colour::Speed, &both, &f.disks);
    let a = render(&layout, &f.disks, &rest, &scale, Some("at rest (t = 0)"))?;
    let title = format!(
        "most expanded phase: φ = {:.2} rad, t = {:.4} s",
        high.phase, high.time
    );
    let b = render(&layout, &f.disks, &high, &scale, Some(&title))?;
    let (w, h) = layout.size;
    let mut rgb = Vec::with_capacity(6 * (w * h) as usize);
    for j in 0..h as usize {
        let row = 3 * w as usize;
        rgb.extend_from_slice(&a.rgb[j * row..(j + 1) * row]);
        rgb.extend_from_slice(&b.rgb[j * row..(j + 1) * row]);
    }
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(&rgb, 2 * w, h, image::ColorType::Rgb8)
        .map_err(|e| format!("cannot encode the packing figure: {e}"))?;
    let file = "fig7_packing.png";
    publish::write_whole(&dir.join(file), &png)?;
    Ok(Some(Figure {
        file: file.into(),
        paper: "packing",
        caption: format!(
            "the bed at rest and at the drive phase of largest mean centre-of-mass height \
             ({:+.4} cm from rest, mean of {} frames at this phase; frame {} of {} shown), coloured by speed",
            best.0 - rest_y,
            best.2,
            best.1,
            f.len()
        ),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(vx: Vec<f64>, vy: Vec<f64>, y: Vec<f64>) -> Frame {
        let n = vx.len();
        Frame {
            x: vec![0.5; n],
            y,
            vx,
            vy,
            omega: (0..n).map(|i| i as f64 - 1.0).collect(),
            ..Frame::default()
        }
    }

    /// Truth: |v − u|² vanishes for disks moving together, and for two equal disks of one
    /// strip moving at ±v it is v² each (u = 0); the speed is |v|.
    #[test]
    fn temperature_is_the_motion_about_the_strip_and_speed_its_length() {
        let disks = Disks {
            radius: vec![0.1; 4],
            mass: vec![1.0; 4],
        };
        // Disks 0, 1 in strip [0, 0.2) cm; 2, 3 in [0.4, 0.6).
        let fr = frame(
            vec![3.0, 3.0, 2.0, -2.0],
            vec![4.0, 4.0, 0.0, 0.0],
            vec![0.05, 0.15, 0.45, 0.55],
        );
        let t = Colour::Temperature.values(&fr, &disks);
        assert_eq!(t, vec![0.0, 0.0, 4.0, 4.0]);
        assert_eq!(Colour::Speed.values(&fr, &disks)[0], 5.0);
        let s = Scale::over(Colour::Spin, &[fr], &disks);
        assert_eq!((s.lo, s.hi), (-2.0, 2.0), "symmetric about no spin");
        assert_eq!(s.rgb(0.0), RGBColor(221, 221, 221));
    }

    #[test]
    fn films_are_gif_or_mp4_by_name() {
        assert_eq!(Container::of(Path::new("a/bed.GIF")), Ok(Container::Gif));
        assert_eq!(Container::of(Path::new("bed.mp4")), Ok(Container::Mp4));
        assert!(Container::of(Path::new("bed.avi"))
            .unwrap_err()
            .contains(".gif or .mp4"));
    }
}
