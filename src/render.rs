//! Rendered episodes: `dexco render` and the best-vs-baseline clips at the end of `codesign`.
//!
//! An episode runs exactly as `evaluate` runs it (same scene, task, engine and controller; an observer
//! passes on the state the controller is shown at each control step). A drawing thread replays those states
//! through MuJoCo's offscreen renderer (EGL, see [`crate::sim::Renderer`]) while the episode runs, one frame
//! per control step, with the time, the rotation so far and the design's name drawn on each frame. Frames go
//! to Debian's `ffmpeg` (H.264, 50 fps) through a pipe; six of them, at even times, make the strip (the
//! paper's Fig. 3).
//!
//! Drawing alongside the episode rather than after it hides most of the frames' cost in the controller's
//! serial parts and the machine's idle time; the controller's random stream and results stay those of
//! `evaluate`, because the drawing thread only reads copies of the states. What drawing takes from the
//! episode shows in the episode's own wall time, so the render's cost is the whole against `evaluate`'s
//! episode (docs/rendering.md, "Cost").

use crate::design::Design;
use crate::metrics::{EpisodeResult, Summary};
use crate::scene::{ObjectSpec, Scene};
use crate::settings::{ControllerKind, Preset, Settings};
use crate::sim::{CameraView, RenderError, Renderer, Sim};
use crate::task::Task;
use plotters::prelude::*;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, Sender, SyncSender, channel, sync_channel};
use std::time::Instant;

/// Frame size of one hand's panel (MuJoCo's offscreen buffer in dexco's scenes is 640 × 480).
pub const WIDTH: usize = 640;
/// See [`WIDTH`].
pub const HEIGHT: usize = 480;
/// Frames per second of the video: one frame per 0.02 s control step, so the video plays in real time.
pub const FPS: usize = 50;
/// Frames in the strip by default.
pub const STRIP_FRAMES: usize = 6;
/// The most frames a strip takes.
pub const MAX_STRIP_FRAMES: usize = 12;

/// Size of one frame in a strip of `n` frames and the size of its caption's text: six or more frames at 400 × 300
/// (the rendered frame scaled by 5/8, a 2400-px strip), fewer frames larger, up to the rendered 640 × 480, with
/// text that stays legible when the strip is shown at a web page's width (about 830 px).
pub fn strip_layout(n: usize) -> ((usize, usize), u32) {
    let width = (2400 / n.max(1)).clamp(400, WIDTH);
    let text = (16 * 6 / n.max(1)).clamp(16, 28) as u32;
    ((width, width * HEIGHT / WIDTH), text)
}

/// The camera: above the palm at an angle, from the wrist side and a little to the thumb's side, so the four
/// fingertips and the object on the palm are all in view.
pub const VIEW: CameraView = CameraView {
    lookat: [-0.04, 0.0, 0.02],
    distance: 0.30,
    azimuth: 150.0,
    elevation: -55.0,
};

/// A hand to render and the name drawn on its frames.
#[derive(Debug, Clone)]
pub struct Entrant {
    pub name: String,
    pub design: Design,
}

/// What to render: the episode's object, controller, settings and seed, shared by every entrant.
#[derive(Debug, Clone)]
pub struct RenderJob {
    /// The hand every entrant's design is built on.
    pub hand: std::sync::Arc<crate::hands::HandSpec>,
    pub entrants: Vec<Entrant>,
    pub object: ObjectSpec,
    pub controller: ControllerKind,
    pub settings: Settings,
    pub seed: u64,
    /// The evaluator preset (written into `episode.json` as `evaluate` does).
    pub preset: Preset,
    /// Frames in `strip.png`, at even times, first and last included.
    pub strip_frames: usize,
}

/// Why rendering failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderFailure {
    /// A system package is missing (the message says which to install): exit code 2.
    #[error("{0}")]
    Missing(String),
    /// The input cannot be rendered (a design whose scene does not build, an unwritable folder): exit code 2.
    #[error("{0}")]
    Input(String),
    /// Something else went wrong (the encoder failed mid-way, a frame failed): exit code 1.
    #[error("{0}")]
    Internal(String),
    /// A frame could not be captioned or the strip written: exit code 1.
    #[error(transparent)]
    Image(#[from] ImageError),
}

/// Why an image could not be drawn on or written.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The PNG file could not be created.
    #[error("{}: {source}", path.display())]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The PNG could not be encoded into it.
    #[error("{}: {source}", path.display())]
    Encode {
        path: PathBuf,
        source: png::EncodingError,
    },
    /// Text could not be drawn: plotters' error, as its debug text.
    #[error("{0}")]
    Draw(String),
}

/// What was written and what it cost.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RenderOutcome {
    pub video: PathBuf,
    pub strip: PathBuf,
    pub episode_json: PathBuf,
    /// Frames in the video (the longest episode's control steps).
    pub frames: usize,
    /// The episodes' own wall time (s), summed over entrants: each result's `wall_s`, as `evaluate` reports
    /// it. The frames are drawn alongside, so this includes whatever drawing took from the episodes.
    pub episode_wall_s: f64,
    /// Wall time of the render beyond the episodes' own (s): opening the renderers and the encoder, setting up
    /// each episode's planner, the frames left when the last episode ended, the encoder's finish, the strip.
    pub render_wall_s: f64,
    /// Of `render_wall_s`, the part after the last episode ended (s).
    pub after_episodes_s: f64,
    /// Frames composed while an episode was still running.
    pub frames_alongside: usize,
    /// The drawing thread's busy time per hand-frame (ms): restoring the state, rendering and reading back,
    /// the text, compositing, handing the frame to the encoder, and the strip; not the time spent waiting for
    /// the episode's next state.
    pub ms_per_frame: f64,
    pub results: Vec<EpisodeResult>,
}

impl RenderOutcome {
    /// Rendering's share of the whole (episodes + rendering).
    pub fn render_share(&self) -> f64 {
        self.render_wall_s / (self.episode_wall_s + self.render_wall_s).max(1e-9)
    }
}

/// What the episode tells the drawing thread, one message per control step and one at the end.
enum Step {
    /// The state the controller is shown at the next control step.
    State(Vec<f64>),
    /// The episode is over.
    End(Box<EpisodeResult>),
}

/// Sends the drawing thread the state the controller is shown at each control step (the world at the start
/// and after every step but the last): the frames are drawn from these states, and the episode is the one
/// `evaluate` runs, since observing does not change it.
struct Recording {
    states: Sender<Step>,
    /// The latest state, sent once another control step follows it.
    pending: Option<Vec<f64>>,
}

impl Recording {
    fn keep(&mut self, sim: &Sim) {
        let mut state = self.pending.take().unwrap_or_default();
        sim.save_state(&mut state);
        self.pending = Some(state);
    }
}

impl crate::evaluation::Observer for Recording {
    fn start(&mut self, sim: &Sim) {
        self.keep(sim);
    }
    fn step(&mut self, _steps: usize, _u: &[f64], sim: &Sim) -> std::ops::ControlFlow<()> {
        if let Some(state) = self.pending.take() {
            // A drawing thread that has stopped (it failed) says why after the episode; the episode goes on.
            let _ = self.states.send(Step::State(state));
        }
        self.keep(sim);
        std::ops::ControlFlow::Continue(())
    }
}

/// Checks that `ffmpeg` runs and has the H.264 encoder; the error names the package to install.
pub fn check_encoder() -> Result<(), RenderFailure> {
    EncoderCheck::start()?.finish()
}

/// [`check_encoder`] in two halves, so that the check (`ffmpeg -encoders`, a tenth of a second or more:
/// ffmpeg loads all its libraries) runs while the renderers open.
struct EncoderCheck(Child);

fn no_encoder() -> RenderFailure {
    RenderFailure::Missing(
        "ffmpeg with libx264 is needed to encode the video: install ffmpeg (apt-get install ffmpeg)".into(),
    )
}

impl EncoderCheck {
    fn start() -> Result<EncoderCheck, RenderFailure> {
        Command::new("ffmpeg")
            .args(["-hide_banner", "-encoders"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map(EncoderCheck)
            .map_err(|_| no_encoder())
    }

    fn finish(self) -> Result<(), RenderFailure> {
        let out = self.0.wait_with_output().map_err(|_| no_encoder())?;
        if !out.status.success() || !String::from_utf8_lossy(&out.stdout).contains("libx264") {
            return Err(no_encoder());
        }
        Ok(())
    }
}

fn from_render(e: RenderError) -> RenderFailure {
    match e {
        RenderError::NoEgl(_) => RenderFailure::Missing(e.to_string()),
        other => RenderFailure::Internal(other.to_string()),
    }
}

/// An RGB image, row-major from the top.
#[derive(Debug, Clone)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Image {
    /// A white image.
    pub fn blank(width: usize, height: usize) -> Image {
        Image {
            width,
            height,
            rgb: vec![255; width * height * 3],
        }
    }

    /// Copies `src` with its top-left corner at (x, y); what falls outside is cut.
    pub fn blit(&mut self, src: &Image, x: usize, y: usize) {
        for row in 0..src.height.min(self.height.saturating_sub(y)) {
            let w = src.width.min(self.width.saturating_sub(x));
            let d = ((y + row) * self.width + x) * 3;
            let s = row * src.width * 3;
            self.rgb[d..d + w * 3].copy_from_slice(&src.rgb[s..s + w * 3]);
        }
    }

    /// Box-filtered downscale to `width × height` (each output pixel averages the input pixels it covers).
    pub fn scaled(&self, width: usize, height: usize) -> Image {
        let mut out = Image::blank(width, height);
        let (fx, fy) = (
            self.width as f64 / width as f64,
            self.height as f64 / height as f64,
        );
        for y in 0..height {
            let (y0, y1) = (
                (y as f64 * fy) as usize,
                (((y + 1) as f64 * fy).ceil() as usize).min(self.height),
            );
            for x in 0..width {
                let (x0, x1) = (
                    (x as f64 * fx) as usize,
                    (((x + 1) as f64 * fx).ceil() as usize).min(self.width),
                );
                let mut acc = [0u32; 3];
                let mut n = 0;
                for sy in y0..y1.max(y0 + 1) {
                    for sx in x0..x1.max(x0 + 1) {
                        let i = (sy * self.width + sx) * 3;
                        for (a, &v) in acc.iter_mut().zip(&self.rgb[i..i + 3]) {
                            *a += v as u32;
                        }
                        n += 1;
                    }
                }
                let o = (y * width + x) * 3;
                for (px, a) in out.rgb[o..o + 3].iter_mut().zip(acc) {
                    *px = (a / n.max(1)) as u8;
                }
            }
        }
        out
    }

    /// Writes a PNG.
    pub fn save_png(&self, path: &Path) -> Result<(), ImageError> {
        let encode = |source| ImageError::Encode {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::create(path).map_err(|source| ImageError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let mut enc = png::Encoder::new(
            std::io::BufWriter::new(file),
            self.width as u32,
            self.height as u32,
        );
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Balanced);
        let mut w = enc.write_header().map_err(encode)?;
        w.write_image_data(&self.rgb).map_err(encode)
    }

    /// Draws lines of text at the top left on a dark box as wide as the text, so they read on any background
    /// and cover no more of the picture than they must.
    pub fn caption(&mut self, lines: &[String], size: u32) -> Result<(), ImageError> {
        let draw = |e| ImageError::Draw(format!("{e:?}"));
        let (w, h) = (self.width as u32, self.height as u32);
        let root = BitMapBackend::with_buffer(&mut self.rgb, (w, h)).into_drawing_area();
        let line_h = size as i32 + size as i32 / 3;
        let band = line_h * lines.len() as i32 + size as i32 / 2;
        let font = ("sans-serif", size).into_font();
        let widest = lines
            .iter()
            .map(|l| {
                root.estimate_text_size(l, &TextStyle::from(font.clone()))
                    .map_or(w, |(tw, _)| tw)
            })
            .max()
            .unwrap_or(0) as i32;
        root.draw(&Rectangle::new(
            [(0, 0), ((widest + size as i32).min(w as i32), band)],
            RGBAColor(0, 0, 0, 0.55).filled(),
        ))
        .map_err(draw)?;
        for (i, line) in lines.iter().enumerate() {
            root.draw(&Text::new(
                line.clone(),
                (size as i32 / 2, size as i32 / 4 + i as i32 * line_h),
                ("sans-serif", size).into_font().color(&WHITE),
            ))
            .map_err(draw)?;
        }
        root.present().map_err(draw)
    }
}

/// The geom groups a frame draws besides MuJoCo's default 0–2: none for a hand with visual geoms there (its
/// meshes stand for its collision geoms), else those of its collision geoms, so that a hand file whose visual
/// meshes were left out (the Shadow hand's, the DEX-EE's) is seen by its collision shapes.
pub fn shown_groups(scene: &Scene) -> Vec<usize> {
    let m = &scene.model;
    let ids = &scene.ids;
    let on_hand = |g: usize| {
        let b = m.geom_bodyid()[g] as usize;
        b == ids.palm_body || ids.finger_bodies.contains(&b)
    };
    let visual_shown = (0..m.ngeom())
        .any(|g| on_hand(g) && !ids.hand_geoms.contains(&g) && m.geom_group()[g] <= 2);
    if visual_shown {
        return Vec::new();
    }
    let mut groups: Vec<usize> = ids
        .hand_geoms
        .iter()
        .map(|&g| m.geom_group()[g].clamp(0, 5) as usize)
        .filter(|&g| g > 2)
        .collect();
    groups.sort_unstable();
    groups.dedup();
    groups
}

/// The colour the backdrop shows beyond the floor's far edge, where MuJoCo leaves its black clear colour: the
/// floor's own far tone, so the picture has no black (or, under a caption, grey) wedge at its top.
pub const SKY: [u8; 3] = [236, 242, 248];

/// Renders a scene's frames in two layers ([`crate::sim::Model::render_layers`]): the planes once, as a
/// backdrop, then each frame's hand and object over it, so the rasteriser draws the floor once rather than
/// on every frame. The picture equals a render of the whole scene (test
/// `a_layered_frame_is_the_whole_scene_rendered`) with MuJoCo's clear colour, pure black, shown as [`SKY`],
/// wherever the foreground is not pure black, which no lit geom of dexco's scenes reaches (the darkest, the
/// hand's 0.2 grey under the headlight's 0.1 ambient, is 5 levels).
pub struct LayeredRenderer {
    renderer: Renderer,
    backdrop: Vec<u8>,
}

impl LayeredRenderer {
    /// `front` and `back` as [`crate::sim::Model::render_layers`] makes them, the camera at `view`, the geoms of
    /// `groups` drawn besides MuJoCo's default ones ([`shown_groups`]).
    pub fn new(
        front: &crate::sim::Model,
        back: &crate::sim::Model,
        view: CameraView,
        groups: &[usize],
    ) -> Result<LayeredRenderer, RenderError> {
        let mut renderer = Renderer::new(back, WIDTH, HEIGHT)?;
        renderer.set_view(view);
        renderer.show_geom_groups(groups);
        // The planes are fixed to the world: any state of the back layer shows them where every frame does.
        let mut planes = Sim::new(back);
        planes.forward();
        let mut backdrop = renderer.render(&mut planes)?.to_vec();
        for px in backdrop.chunks_exact_mut(3) {
            if px == [0, 0, 0] {
                px.copy_from_slice(&SKY);
            }
        }
        // The two layers have the same sizes, so the context made for one draws the other.
        debug_assert_eq!(front.offscreen_size(), back.offscreen_size());
        Ok(LayeredRenderer { renderer, backdrop })
    }

    /// Renders `sim` (a simulation of the front layer, after [`Sim::forward`]) over the backdrop into `out`
    /// (RGB, `WIDTH × HEIGHT × 3`).
    pub fn render(&mut self, sim: &mut Sim, out: &mut [u8]) -> Result<(), RenderError> {
        let front = self.renderer.render(sim)?;
        for ((o, f), b) in out
            .chunks_exact_mut(3)
            .zip(front.chunks_exact(3))
            .zip(self.backdrop.chunks_exact(3))
        {
            o.copy_from_slice(if f == [0, 0, 0] { b } else { f });
        }
        Ok(())
    }
}

/// What a hand's frame shows besides the picture.
struct Panel {
    time_s: f64,
    rotation: f64,
    ended: bool,
}

/// One hand's episode as the drawing thread sees it: the states received so far and, once it is over, its
/// result.
struct Feed {
    states: Vec<Vec<f64>>,
    result: Option<EpisodeResult>,
    from: Receiver<Step>,
}

impl Feed {
    /// Waits until state `k` has arrived or the episode is over.
    fn reach(&mut self, k: usize) -> Result<(), RenderFailure> {
        while self.states.len() <= k && self.result.is_none() {
            match self.from.recv() {
                Ok(Step::State(s)) => self.states.push(s),
                Ok(Step::End(r)) => self.result = Some(*r),
                Err(_) => {
                    return Err(RenderFailure::Internal(
                        "an episode stopped before its end".into(),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Frame `k`'s state (the last one again once the episode has ended; none if it had no step) and whether
    /// the episode has ended by then. Call [`Feed::reach`] first.
    fn at(&self, k: usize) -> (usize, Option<&[f64]>, bool) {
        let n = self.states.len();
        let j = k.min(n.saturating_sub(1));
        (
            j,
            self.states.get(j).map(Vec::as_slice),
            self.result.is_some() && k >= n,
        )
    }
}

/// Draws one hand's frames from its states.
struct Player<'s> {
    name: &'s str,
    scene: &'s Scene,
    task: Task,
    sim: Sim<'s>,
    renderer: LayeredRenderer,
    /// The last frame rendered (reused: a frame is 0.9 MB).
    image: Image,
    rotation: f64,
    /// The rotation shown on each frame drawn so far (the strip's text, drawn after the last frame).
    rotations: Vec<f64>,
    /// Control step (s).
    dt: f64,
}

impl<'s> Player<'s> {
    fn new(
        name: &'s str,
        scene: &'s Scene,
        (front, back): &'s (crate::sim::Model, crate::sim::Model),
    ) -> Result<Player<'s>, RenderFailure> {
        let renderer =
            LayeredRenderer::new(front, back, VIEW, &shown_groups(scene)).map_err(from_render)?;
        Ok(Player {
            name,
            scene,
            task: Task::new(scene, crate::task::TaskConfig::default()),
            sim: Sim::new(front),
            renderer,
            image: Image::blank(WIDTH, HEIGHT),
            rotation: 0.0,
            rotations: Vec::new(),
            // The world's control step (the controller may plan on a coarser model; the world steps at its own dt).
            dt: scene.model.timestep()
                * crate::rollout::substeps_for(scene.model.timestep()) as f64,
        })
    }

    /// Puts the simulation in `state` (the home posture for none) and renders it into `self.image`.
    fn show(&mut self, state: Option<&[f64]>) -> Result<(), RenderFailure> {
        match state {
            Some(state) => self
                .sim
                .restore_state(state)
                .map_err(|e| RenderFailure::Internal(e.to_string()))?,
            None => self.scene.reset_to_home(&mut self.sim),
        }
        self.sim.forward();
        self.renderer
            .render(&mut self.sim, &mut self.image.rgb)
            .map_err(from_render)
    }

    /// Frame `k` (the next one: frames are drawn in order), into `self.image`.
    fn frame(&mut self, feed: &Feed, k: usize) -> Result<Panel, RenderFailure> {
        let (j, state, ended) = feed.at(k);
        self.show(state)?;
        if !ended && k > 0 {
            // The episode's rotation is ∫ω_z dt over the steps; summing the recorded states' ω_z gives it to
            // within one step's integration order.
            self.rotation += self.task.observe(&self.sim).omega[2] * self.dt;
        }
        self.rotations.push(self.rotation);
        Ok(Panel {
            time_s: j as f64 * self.dt,
            rotation: self.rotation,
            ended,
        })
    }

    /// Frame `k`, drawn again after the last frame, scaled for the strip and captioned (with the hand's name
    /// on the first).
    fn strip_frame(
        &mut self,
        feed: &Feed,
        k: usize,
        first: Option<&str>,
        n: usize,
    ) -> Result<Image, RenderFailure> {
        let (j, state, _) = feed.at(k);
        self.show(state)?;
        let ((w, h), text) = strip_layout(n);
        let mut small = self.image.scaled(w, h);
        let mut lines = vec![format!(
            "t = {:.2} s   {:+.2} rad",
            j as f64 * self.dt,
            self.rotations.get(k).copied().unwrap_or(self.rotation)
        )];
        if let Some(about) = first {
            lines.insert(0, format!("{}: {about}", self.name));
        }
        small.caption(&lines, text)?;
        Ok(small)
    }
}

/// The lines drawn on a frame.
fn frame_text(name: &str, p: &Panel, result: Option<&EpisodeResult>) -> Vec<String> {
    let mut status = String::new();
    if p.ended {
        status = match result.map(|r| (r.dropped, r.time_to_drop_s)) {
            Some((true, Some(t))) => format!("  (dropped at {t:.2} s)"),
            _ => "  (ended)".into(),
        };
    }
    vec![
        name.to_string(),
        format!(
            "t = {:.2} s   rotation = {:+.2} rad{status}",
            p.time_s, p.rotation
        ),
    ]
}

/// x264's preset. `ultrafast` encodes a frame in about a third of `veryfast`'s CPU time (0.9 against 3 ms
/// per 640 × 480 frame, one thread) for a file about 3 times the size (850 against 270 kB for 200 frames at
/// crf 26, the same quality target): on 2 cores the encoder's time is taken from the episode's rollouts, and
/// the video is small either way (docs/rendering.md, "Cost").
const X264_PRESET: &str = "ultrafast";

/// Frames the encoder may hold before the drawing thread waits for it.
const ENCODER_QUEUE: usize = 4;

/// Converts an RGB frame (even width and height) to planar YUV 4:2:0 (BT.601, limited range: what ffmpeg
/// assumes of untagged `yuv420p`, and what its own conversion of `rgb24` made): `out` gets the Y plane, then U
/// and V, each chroma sample from the mean of a 2 × 2 block.
pub fn rgb_to_yuv420(rgb: &[u8], width: usize, height: usize, out: &mut Vec<u8>) {
    assert!(
        width.is_multiple_of(2) && height.is_multiple_of(2) && rgb.len() == width * height * 3,
        "rgb_to_yuv420 needs an even-sized RGB frame"
    );
    let (cw, ch) = (width / 2, height / 2);
    out.resize(width * height + 2 * cw * ch, 0);
    let (y_plane, chroma) = out.split_at_mut(width * height);
    let (u_plane, v_plane) = chroma.split_at_mut(cw * ch);
    let luma = |p: &[u8]| {
        (((66 * p[0] as i32 + 129 * p[1] as i32 + 25 * p[2] as i32 + 128) >> 8) + 16) as u8
    };
    // One pass over each pair of rows: the four luma samples of a 2 × 2 block and its chroma sample together,
    // so each pixel is read once.
    let rows = rgb
        .chunks_exact(2 * width * 3)
        .zip(y_plane.chunks_exact_mut(2 * width));
    let chroma_rows = u_plane
        .chunks_exact_mut(cw)
        .zip(v_plane.chunks_exact_mut(cw));
    for ((pair, y_pair), (u_row, v_row)) in rows.zip(chroma_rows) {
        let (top, bottom) = pair.split_at(width * 3);
        let (y_top, y_bottom) = y_pair.split_at_mut(width);
        let blocks = top
            .chunks_exact(6)
            .zip(bottom.chunks_exact(6))
            .zip(y_top.chunks_exact_mut(2).zip(y_bottom.chunks_exact_mut(2)));
        for (((t, b), (yt, yb)), (u, v)) in blocks.zip(u_row.iter_mut().zip(v_row.iter_mut())) {
            yt[0] = luma(&t[0..3]);
            yt[1] = luma(&t[3..6]);
            yb[0] = luma(&b[0..3]);
            yb[1] = luma(&b[3..6]);
            let r = t[0] as i32 + t[3] as i32 + b[0] as i32 + b[3] as i32;
            let g = t[1] as i32 + t[4] as i32 + b[1] as i32 + b[4] as i32;
            let bl = t[2] as i32 + t[5] as i32 + b[2] as i32 + b[5] as i32;
            // Sums of four samples: the coefficients' scale is 2^10 rather than 2^8.
            *u = (((-38 * r - 74 * g + 112 * bl + 512) >> 10) + 128) as u8;
            *v = (((112 * r - 94 * g - 18 * bl + 512) >> 10) + 128) as u8;
        }
    }
}

/// An ffmpeg process reading raw YUV 4:2:0 frames from a pipe and writing H.264. A thread of its own converts
/// each RGB frame and writes it into the pipe, so drawing the next frame waits neither for the conversion nor
/// for ffmpeg to read the last one; it hands the RGB buffers back for reuse. Converting here rather than in
/// ffmpeg halves what goes through the pipe and costs less than ffmpeg's generic `rgb24` path.
struct Encoder {
    child: Child,
    frames: Option<SyncSender<Vec<u8>>>,
    spare: Receiver<Vec<u8>>,
    writer: Option<std::thread::JoinHandle<std::io::Result<()>>>,
    frame_len: usize,
}

impl Encoder {
    fn start(path: &Path, width: usize, height: usize) -> Result<Encoder, RenderFailure> {
        let mut child = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo"])
            .args(["-pix_fmt", "yuv420p", "-s", &format!("{width}x{height}")])
            .args(["-r", &FPS.to_string(), "-i", "-"])
            .args(["-c:v", "libx264", "-preset", X264_PRESET, "-crf", "26"])
            // One encoding thread: it keeps up with the frames, and more would only contend with the episode.
            .args(["-threads", "1"])
            // yuv420p and faststart: what browsers and players expect of an mp4.
            .args(["-pix_fmt", "yuv420p", "-movflags", "+faststart"])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                RenderFailure::Missing(format!("cannot start ffmpeg ({e}): install ffmpeg"))
            })?;
        let mut stdin = child
            .stdin
            .take()
            .ok_or_else(|| RenderFailure::Internal("ffmpeg's input is closed".into()))?;
        let (frames, queue) = sync_channel::<Vec<u8>>(ENCODER_QUEUE);
        let (give_back, spare) = channel();
        let writer = std::thread::Builder::new()
            .name("dexco-encoder".into())
            .spawn(move || -> std::io::Result<()> {
                let mut yuv = Vec::new();
                for frame in queue {
                    rgb_to_yuv420(&frame, width, height, &mut yuv);
                    let _ = give_back.send(frame);
                    stdin.write_all(&yuv)?;
                }
                // Dropping `stdin` closes the pipe: ffmpeg finishes the file.
                Ok(())
            })
            .map_err(|e| {
                RenderFailure::Internal(format!("cannot start the encoder's thread: {e}"))
            })?;
        Ok(Encoder {
            child,
            frames: Some(frames),
            spare,
            writer: Some(writer),
            frame_len: width * height * 3,
        })
    }

    /// A frame buffer to fill: one the writer is done with, or a new one.
    fn buffer(&self) -> Vec<u8> {
        self.spare
            .try_recv()
            .unwrap_or_else(|_| vec![0; self.frame_len])
    }

    fn push(&mut self, frame: Vec<u8>) -> Result<(), RenderFailure> {
        let sent = self.frames.as_ref().map(|f| f.send(frame).is_ok());
        if sent != Some(true) {
            // The writer has stopped: ffmpeg stopped reading. `finish` says why.
            return Err(self.stop());
        }
        Ok(())
    }

    /// Stops the writer and returns what went wrong with ffmpeg.
    fn stop(&mut self) -> RenderFailure {
        drop(self.frames.take());
        let write = match self.writer.take().map(|w| w.join()) {
            Some(Ok(Err(e))) => format!("ffmpeg stopped reading frames: {e}"),
            _ => "ffmpeg stopped reading frames".into(),
        };
        let _ = self.child.kill();
        let mut stderr = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut e, &mut stderr);
        }
        let _ = self.child.wait();
        match stderr.trim() {
            "" => RenderFailure::Internal(write),
            why => RenderFailure::Internal(format!("{write}: {why}")),
        }
    }

    /// Closes ffmpeg's input once every frame is written; ffmpeg then finishes the file while the caller goes
    /// on (the strip), until [`Encoder::finish`].
    fn close(&mut self) -> Result<(), RenderFailure> {
        drop(self.frames.take());
        let written = self.writer.take().map(|w| w.join());
        if !matches!(written, Some(Ok(Ok(())))) {
            return Err(self.stop());
        }
        Ok(())
    }

    /// Waits for ffmpeg to finish the file (call [`Encoder::close`] first).
    fn finish(self) -> Result<(), RenderFailure> {
        let out = self
            .child
            .wait_with_output()
            .map_err(|e| RenderFailure::Internal(format!("ffmpeg: {e}")))?;
        if !out.status.success() {
            return Err(RenderFailure::Internal(format!(
                "ffmpeg failed: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        Ok(())
    }
}

/// Frame indices of the strip: `n` at even times over `frames` frames, first and last included.
pub fn strip_indices(frames: usize, n: usize) -> Vec<usize> {
    if frames == 0 {
        return Vec::new();
    }
    if n <= 1 || frames == 1 {
        return vec![0];
    }
    (0..n)
        .map(|i| (i * (frames - 1) + (n - 1) / 2) / (n - 1))
        .collect()
}

/// What the drawing thread did.
struct Drawn {
    frames: usize,
    /// Time spent drawing, captioning, compositing and handing frames to the encoder, and on the strip (s): not
    /// the time spent waiting for states.
    busy_s: f64,
    /// Frames composed before the last episode ended.
    alongside: usize,
    results: Vec<EpisodeResult>,
}

/// The drawing thread: opens a renderer per hand and the encoder, says so on `ready` (or why not), then draws
/// frame `k` as soon as every hand's state `k` has arrived (or its episode has ended), and draws the strip
/// while ffmpeg finishes the video.
fn draw(
    names: &[&str],
    scenes: &[Scene],
    mut feeds: Vec<Feed>,
    out: &Path,
    (strip_frames, about): (usize, &str),
    ready: Sender<bool>,
) -> Result<Drawn, RenderFailure> {
    let models: Vec<_> = scenes.iter().map(|s| s.model.render_layers()).collect();
    let opened = EncoderCheck::start().and_then(|check| {
        let players = names
            .iter()
            .zip(scenes)
            .zip(&models)
            .map(|((name, scene), model)| Player::new(name, scene, model))
            .collect::<Result<Vec<_>, _>>();
        // The encoder's verdict first: a machine without ffmpeg is told so whatever EGL says.
        check.finish()?;
        let players = players?;
        let encoder = Encoder::start(&out.join("rollout.mp4"), WIDTH * scenes.len(), HEIGHT)?;
        Ok((players, encoder))
    });
    let (mut players, mut encoder) = match opened {
        Ok(v) => {
            let _ = ready.send(true);
            v
        }
        Err(e) => {
            let _ = ready.send(false);
            return Err(e);
        }
    };

    let mut busy = 0.0;
    let mut alongside = 0;
    let mut k = 0;
    loop {
        for feed in feeds.iter_mut() {
            feed.reach(k)?;
        }
        let over = feeds.iter().all(|f| f.result.is_some());
        let frames = feeds
            .iter()
            .map(|f| f.states.len())
            .max()
            .unwrap_or(0)
            .max(1);
        if over && k >= frames {
            break;
        }
        if !over {
            alongside += 1;
        }
        let started = Instant::now();
        let mut composite = encoder.buffer();
        for (i, (player, feed)) in players.iter_mut().zip(&feeds).enumerate() {
            let panel = player.frame(feed, k)?;
            let text = frame_text(player.name, &panel, feed.result.as_ref());
            player.image.caption(&text, 20)?;
            let mut frame = Image {
                width: WIDTH * feeds.len(),
                height: HEIGHT,
                rgb: composite,
            };
            frame.blit(&player.image, i * WIDTH, 0);
            composite = frame.rgb;
        }
        encoder.push(composite)?;
        busy += started.elapsed().as_secs_f64();
        k += 1;
    }
    let frames = k;
    encoder.close()?;

    let started = Instant::now();
    let ((fw, fh), _) = strip_layout(strip_frames);
    let mut strip = Image::blank(fw * strip_frames, fh * players.len());
    for (slot, &pick) in strip_indices(frames, strip_frames).iter().enumerate() {
        for (i, (player, feed)) in players.iter_mut().zip(&feeds).enumerate() {
            let small =
                player.strip_frame(feed, pick, (slot == 0).then_some(about), strip_frames)?;
            strip.blit(&small, slot * fw, i * fh);
        }
    }
    strip.save_png(&out.join("strip.png"))?;
    busy += started.elapsed().as_secs_f64();
    encoder.finish()?;
    Ok(Drawn {
        frames,
        busy_s: busy,
        alongside,
        results: feeds.into_iter().filter_map(|f| f.result).collect(),
    })
}

/// Runs the job's episodes, renders them side by side and writes `rollout.mp4`, `strip.png` and
/// `episode.json` into `out`. `progress` gets a line of text per phase. An error MuJoCo raises while
/// rendering is returned, not an exit.
///
/// Frames are drawn on a thread of their own while the episodes run: frame `k` as soon as every hand has
/// reached control step `k`, i.e. alongside the last hand's episode (alongside the only one for one hand).
/// The episodes themselves are `evaluate`'s: the drawing thread only reads the states they send.
pub fn render(
    job: &RenderJob,
    out: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<RenderOutcome, RenderFailure> {
    crate::sim::contain(|| render_unguarded(job, out, progress))
        .unwrap_or_else(|e| Err(RenderFailure::Internal(format!("MuJoCo: {e}"))))
}

fn render_unguarded(
    job: &RenderJob,
    out: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<RenderOutcome, RenderFailure> {
    if job.entrants.is_empty() {
        return Err(RenderFailure::Input("nothing to render: no design".into()));
    }
    // Fail before the episodes run, not after: the folder, every design's scene, then (on the drawing thread)
    // the encoder and an EGL context.
    std::fs::create_dir_all(out)
        .map_err(|e| RenderFailure::Input(format!("cannot create {}: {e}", out.display())))?;
    let scenes = job
        .entrants
        .iter()
        .map(|e| {
            Scene::build_on(job.hand.clone(), &e.design, &job.object).map_err(|err| {
                RenderFailure::Input(format!("design '{}' on {}: {err}", e.name, job.object.name))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let names: Vec<&str> = job.entrants.iter().map(|e| e.name.as_str()).collect();
    // What the strip's first frames name besides the hand: the episode's object and seed.
    let about = format!("{}, seed {}", job.object.name, job.seed);

    let started = Instant::now();
    let (senders, feeds): (Vec<_>, Vec<_>) = scenes
        .iter()
        .map(|_| {
            let (tx, rx) = channel();
            (
                tx,
                Feed {
                    states: Vec::new(),
                    result: None,
                    from: rx,
                },
            )
        })
        .unzip();
    let (ready_tx, ready) = channel();
    let (drawn, episode_end) = std::thread::scope(|s| {
        let drawer = std::thread::Builder::new()
            .name("dexco-render".into())
            .spawn_scoped(s, || {
                crate::sim::contain(|| {
                    draw(
                        &names,
                        &scenes,
                        feeds,
                        out,
                        (job.strip_frames, &about),
                        ready_tx,
                    )
                })
                .unwrap_or_else(|e| Err(RenderFailure::Internal(format!("MuJoCo: {e}"))))
            })
            .map_err(|e| {
                RenderFailure::Internal(format!("cannot start the drawing thread: {e}"))
            })?;
        let joined = |drawer: std::thread::ScopedJoinHandle<'_, _>| {
            drawer
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        };
        if ready.recv() != Ok(true) {
            return joined(drawer).map(|d| (d, Instant::now()));
        }
        progress(&format!(
            "drawing {} hand(s) to {} alongside the episodes",
            scenes.len(),
            out.join("rollout.mp4").display()
        ));
        // One hand after another: the drawing thread draws frame `k` once every hand has reached it.
        let runner = crate::evaluation::Runner {
            controller: job.controller,
            settings: &job.settings,
            workers: 1,
        };
        for ((entrant, scene), states) in job.entrants.iter().zip(&scenes).zip(senders) {
            progress(&format!(
                "episode: {} on {} (seed {}, {} steps)",
                entrant.name, job.object.name, job.seed, job.settings.episode.steps
            ));
            let mut rec = Recording {
                states,
                pending: None,
            };
            let object = crate::evaluation::ObjectScene {
                object: &job.object.name,
                scene: Ok(scene),
            };
            let result = runner.run_one(object, job.seed, None, &mut rec);
            let _ = rec.states.send(Step::End(Box::new(result)));
        }
        let episode_end = Instant::now();
        joined(drawer).map(|d| (d, episode_end))
    })?;
    let whole = started.elapsed().as_secs_f64();
    let episode_wall_s: f64 = drawn.results.iter().map(|r| r.wall_s).sum();
    let tail_s = (Instant::now() - episode_end).as_secs_f64();

    let docs: Vec<serde_json::Value> = drawn
        .results
        .iter()
        .zip(&job.entrants)
        .map(|(r, e)| {
            let results = vec![r.clone()];
            let mut doc = crate::evaluation::report_json(
                job.preset,
                &job.hand,
                &e.design,
                job.controller,
                &job.settings,
                &results,
                &Summary::of(&results),
            );
            doc["name"] = serde_json::Value::String(e.name.clone());
            doc
        })
        .collect();
    let json = if docs.len() == 1 {
        docs[0].clone()
    } else {
        serde_json::Value::Array(docs)
    };
    let episode_json = out.join("episode.json");
    std::fs::write(
        &episode_json,
        serde_json::to_string_pretty(&json).map_err(|e| RenderFailure::Internal(e.to_string()))?,
    )
    .map_err(|e| RenderFailure::Input(format!("cannot write {}: {e}", episode_json.display())))?;

    Ok(RenderOutcome {
        video: out.join("rollout.mp4"),
        strip: out.join("strip.png"),
        episode_json,
        frames: drawn.frames,
        episode_wall_s,
        render_wall_s: (whole - episode_wall_s).max(0.0),
        after_episodes_s: tail_s,
        frames_alongside: drawn.alongside,
        ms_per_frame: 1000.0 * drawn.busy_s / (drawn.frames * scenes.len()) as f64,
        results: drawn.results,
    })
}
