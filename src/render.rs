//! Rendered episodes: `dexco render` and the best-vs-baseline clips at the end of `codesign`.
//!
//! An episode runs exactly as `evaluate` runs it (same scene, task, engine and controller; the controller is
//! wrapped only to record the state it is shown at each control step). The recorded states are then replayed
//! through MuJoCo's offscreen renderer (EGL, see [`crate::sim::Renderer`]), one frame per control step, with
//! the time, the rotation so far and the design's name drawn on each frame. Frames go to Debian's `ffmpeg`
//! (H.264, 50 fps) through a pipe; six of them, at even times, make the strip (the paper's Fig. 3).
//!
//! Rendering after the episode rather than during it keeps the episode's wall time the episode's own, so the
//! render's cost is measured apart, and the controller's random stream and results are those of `evaluate`.

use crate::config::{ControllerKind, Preset, Settings};
use crate::control::Controller;
use crate::design::Design;
use crate::episode::{EpisodeResult, Summary};
use crate::rollout::RolloutEngine;
use crate::scene::{ObjectSpec, Scene};
use crate::sim::{CameraView, RenderError, Renderer, Sim};
use crate::task::Task;
use plotters::prelude::*;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Instant;

/// Frame size of one hand's panel (MuJoCo's offscreen buffer in dexco's scenes is 640 × 480).
pub const WIDTH: usize = 640;
/// See [`WIDTH`].
pub const HEIGHT: usize = 480;
/// Frames per second of the video: one frame per 0.02 s control step, so the video plays in real time.
pub const FPS: usize = 50;
/// Frames in the strip.
pub const STRIP_FRAMES: usize = 6;
/// Size of one frame in the strip (the rendered frame scaled by 5/8).
pub const STRIP_FRAME: (usize, usize) = (400, 300);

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
    pub entrants: Vec<Entrant>,
    pub object: ObjectSpec,
    pub controller: ControllerKind,
    pub settings: Settings,
    pub seed: u64,
    /// The evaluator preset (written into `episode.json` as `evaluate` does).
    pub preset: Preset,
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
}

/// What was written and what it cost.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RenderOutcome {
    pub video: PathBuf,
    pub strip: PathBuf,
    pub episode_json: PathBuf,
    /// Frames in the video (the longest episode's control steps).
    pub frames: usize,
    /// Wall time of the episodes (s), summed over entrants.
    pub episode_wall_s: f64,
    /// Wall time of rendering, drawing the text, encoding and the strip (s).
    pub render_wall_s: f64,
    /// Rendering time per hand-frame (ms): `render_wall_s` / (frames × entrants).
    pub ms_per_frame: f64,
    pub results: Vec<EpisodeResult>,
}

impl RenderOutcome {
    /// Rendering's share of the whole (episodes + rendering).
    pub fn render_share(&self) -> f64 {
        self.render_wall_s / (self.episode_wall_s + self.render_wall_s).max(1e-9)
    }
}

/// Passes every call to the controller it wraps and keeps the state shown at each step: the frames are
/// rendered from these states, and the episode is the one `evaluate` runs.
struct Recording<'c> {
    inner: &'c mut dyn Controller,
    states: Vec<Vec<f64>>,
}

impl Controller for Recording<'_> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn reset(&mut self, home_ctrl: &[f64], seed: u64) {
        self.states.clear();
        self.inner.reset(home_ctrl, seed);
    }
    fn act(&mut self, engine: &RolloutEngine, state: &[f64], u_prev: &[f64]) -> Vec<f64> {
        self.states.push(state.to_vec());
        self.inner.act(engine, state, u_prev)
    }
}

/// Checks that `ffmpeg` runs and has the H.264 encoder; the error names the package to install.
pub fn check_encoder() -> Result<(), RenderFailure> {
    let missing = || {
        RenderFailure::Missing(
            "ffmpeg with libx264 is needed to encode the video: install ffmpeg (apt-get install ffmpeg)".into(),
        )
    };
    let out = Command::new("ffmpeg")
        .args(["-hide_banner", "-encoders"])
        .stdin(Stdio::null())
        .output()
        .map_err(|_| missing())?;
    if !out.status.success() || !String::from_utf8_lossy(&out.stdout).contains("libx264") {
        return Err(missing());
    }
    Ok(())
}

fn from_render(e: RenderError) -> RenderFailure {
    match e {
        RenderError::NoEgl(_) => RenderFailure::Missing(e.to_string()),
        other => RenderFailure::Internal(other.to_string()),
    }
}

/// One entrant's scene, episode and recorded states.
struct Take {
    name: String,
    scene: Scene,
    result: EpisodeResult,
    states: Vec<Vec<f64>>,
    /// Control step (s).
    dt: f64,
}

fn run_take(
    entrant: &Entrant,
    job: &RenderJob,
    progress: &mut dyn FnMut(usize),
) -> Result<Take, RenderFailure> {
    let scene = Scene::build(&entrant.design, &job.object).map_err(|e| {
        RenderFailure::Input(format!(
            "design '{}' on {}: {e}",
            entrant.name, job.object.name
        ))
    })?;
    let mut inner =
        crate::evaluate::make_controller(job.controller, &job.settings, scene.model.nu());
    let mut rec = Recording {
        inner: inner.as_mut(),
        states: Vec::new(),
    };
    let result = crate::evaluate::episode_with(&scene, &mut rec, &job.settings, job.seed, progress);
    let states = rec.states;
    // The world's control step (the controller may plan on a coarser model; the world steps at its own dt).
    let dt = scene.model.timestep() * crate::rollout::substeps_for(scene.model.timestep()) as f64;
    Ok(Take {
        name: entrant.name.clone(),
        scene,
        result,
        states,
        dt,
    })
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
    pub fn save_png(&self, path: &Path) -> Result<(), String> {
        let file = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut enc = png::Encoder::new(
            std::io::BufWriter::new(file),
            self.width as u32,
            self.height as u32,
        );
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Balanced);
        let mut w = enc
            .write_header()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        w.write_image_data(&self.rgb)
            .map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Draws lines of text at the top left on a dark band, so they read on any background.
    pub fn caption(&mut self, lines: &[String], size: u32) -> Result<(), String> {
        let (w, h) = (self.width as u32, self.height as u32);
        let root = BitMapBackend::with_buffer(&mut self.rgb, (w, h)).into_drawing_area();
        let line_h = size as i32 + size as i32 / 3;
        let band = line_h * lines.len() as i32 + size as i32 / 2;
        root.draw(&Rectangle::new(
            [(0, 0), (w as i32, band)],
            RGBAColor(0, 0, 0, 0.55).filled(),
        ))
        .map_err(|e| format!("{e:?}"))?;
        for (i, line) in lines.iter().enumerate() {
            root.draw(&Text::new(
                line.clone(),
                (size as i32 / 2, size as i32 / 4 + i as i32 * line_h),
                ("sans-serif", size).into_font().color(&WHITE),
            ))
            .map_err(|e| format!("{e:?}"))?;
        }
        root.present().map_err(|e| format!("{e:?}"))
    }
}

/// A hand's frame and the text on it, for frame `k` of a take.
struct Panel {
    image: Image,
    time_s: f64,
    rotation: f64,
    ended: bool,
}

/// Replays one take frame by frame.
struct Player<'s> {
    take: &'s Take,
    task: Task,
    sim: Sim<'s>,
    renderer: Renderer,
    rotation: f64,
    next: usize,
    dt: f64,
}

impl<'s> Player<'s> {
    fn new(
        take: &'s Take,
        render_model: &'s crate::sim::Model,
    ) -> Result<Player<'s>, RenderFailure> {
        let mut renderer = Renderer::new(render_model, WIDTH, HEIGHT).map_err(from_render)?;
        renderer.set_view(VIEW);
        let task = Task::new(&take.scene, crate::task::TaskConfig::default());
        Ok(Player {
            take,
            task,
            sim: Sim::new(render_model),
            renderer,
            rotation: 0.0,
            next: 0,
            dt: take.dt,
        })
    }

    /// The next frame (the last one again once the episode has ended, marked as ended).
    fn frame(&mut self) -> Result<Panel, RenderFailure> {
        let n = self.take.states.len();
        let k = self.next.min(n.saturating_sub(1));
        let ended = self.next >= n;
        self.next += 1;
        if let Some(state) = self.take.states.get(k) {
            self.sim
                .restore_state(state)
                .map_err(|e| RenderFailure::Internal(e.to_string()))?;
        } else {
            self.take.scene.reset_to_home(&mut self.sim);
        }
        self.sim.forward();
        if !ended && k > 0 {
            // The episode's rotation is ∫ω_z dt over the steps; summing the recorded states' ω_z gives it to
            // within one step's integration order.
            self.rotation += self.task.observe(&self.sim).omega[2] * self.dt;
        }
        let rgb = self
            .renderer
            .render(&mut self.sim)
            .map_err(from_render)?
            .to_vec();
        Ok(Panel {
            image: Image {
                width: WIDTH,
                height: HEIGHT,
                rgb,
            },
            time_s: k as f64 * self.dt,
            rotation: self.rotation,
            ended,
        })
    }
}

/// The lines drawn on a frame.
fn frame_text(name: &str, p: &Panel, result: &EpisodeResult) -> Vec<String> {
    let mut status = String::new();
    if p.ended {
        status = match (result.dropped, result.time_to_drop_s) {
            (true, Some(t)) => format!("  (dropped at {t:.2} s)"),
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

/// An ffmpeg process reading raw RGB frames from a pipe and writing H.264.
struct Encoder {
    child: Child,
}

impl Encoder {
    fn start(path: &Path, width: usize, height: usize) -> Result<Encoder, RenderFailure> {
        let child = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo"])
            .args(["-pix_fmt", "rgb24", "-s", &format!("{width}x{height}")])
            .args(["-r", &FPS.to_string(), "-i", "-"])
            // yuv420p and faststart: what browsers and players expect of an mp4.
            .args(["-c:v", "libx264", "-preset", "veryfast", "-crf", "26"])
            .args(["-pix_fmt", "yuv420p", "-movflags", "+faststart"])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                RenderFailure::Missing(format!("cannot start ffmpeg ({e}): install ffmpeg"))
            })?;
        Ok(Encoder { child })
    }

    fn push(&mut self, frame: &Image) -> Result<(), RenderFailure> {
        let stdin = self
            .child
            .stdin
            .as_mut()
            .ok_or_else(|| RenderFailure::Internal("ffmpeg's input is closed".into()))?;
        stdin
            .write_all(&frame.rgb)
            .map_err(|e| RenderFailure::Internal(format!("ffmpeg stopped reading frames: {e}")))
    }

    fn finish(mut self) -> Result<(), RenderFailure> {
        drop(self.child.stdin.take());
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

/// Runs the job's episodes, renders them side by side and writes `rollout.mp4`, `strip.png` and
/// `episode.json` into `out`. `progress` gets a line of text per phase. An error MuJoCo raises while
/// rendering is returned, not an exit.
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
    // Fail before the episodes run, not after: the encoder, the folder, then an EGL context.
    check_encoder()?;
    std::fs::create_dir_all(out)
        .map_err(|e| RenderFailure::Input(format!("cannot create {}: {e}", out.display())))?;
    {
        let probe = Scene::build(&Design::baseline(), &ObjectSpec::cube())
            .map_err(|e| RenderFailure::Internal(e.to_string()))?;
        Renderer::new(&probe.model.render_copy(), WIDTH, HEIGHT).map_err(from_render)?;
    }

    let started = Instant::now();
    let mut takes = Vec::new();
    for entrant in &job.entrants {
        progress(&format!(
            "episode: {} on {} (seed {}, {} steps)",
            entrant.name, job.object.name, job.seed, job.settings.episode.steps
        ));
        takes.push(run_take(entrant, job, &mut |_| {})?);
    }
    let episode_wall_s = started.elapsed().as_secs_f64();

    let render_started = Instant::now();
    let models: Vec<_> = takes.iter().map(|t| t.scene.model.render_copy()).collect();
    let mut players = takes
        .iter()
        .zip(&models)
        .map(|(t, m)| Player::new(t, m))
        .collect::<Result<Vec<_>, _>>()?;
    let frames = takes
        .iter()
        .map(|t| t.states.len())
        .max()
        .unwrap_or(0)
        .max(1);
    let picks = strip_indices(frames, STRIP_FRAMES);
    let video = out.join("rollout.mp4");
    let mut encoder = Encoder::start(&video, WIDTH * takes.len(), HEIGHT)?;
    let mut strip = Image::blank(STRIP_FRAME.0 * STRIP_FRAMES, STRIP_FRAME.1 * takes.len());
    progress(&format!(
        "rendering {frames} frames × {} hands to {}",
        takes.len(),
        video.display()
    ));
    let mut composite = Image::blank(WIDTH * takes.len(), HEIGHT);
    for k in 0..frames {
        for (i, player) in players.iter_mut().enumerate() {
            let mut panel = player.frame()?;
            if let Some(slot) = picks.iter().position(|&p| p == k) {
                let mut small = panel.image.scaled(STRIP_FRAME.0, STRIP_FRAME.1);
                let mut lines = vec![format!(
                    "t = {:.2} s   {:+.2} rad",
                    panel.time_s, panel.rotation
                )];
                if slot == 0 {
                    lines.insert(0, player.take.name.clone());
                }
                small.caption(&lines, 16).map_err(RenderFailure::Internal)?;
                strip.blit(&small, slot * STRIP_FRAME.0, i * STRIP_FRAME.1);
            }
            let text = frame_text(&player.take.name, &panel, &player.take.result);
            panel
                .image
                .caption(&text, 20)
                .map_err(RenderFailure::Internal)?;
            composite.blit(&panel.image, i * WIDTH, 0);
        }
        encoder.push(&composite)?;
    }
    encoder.finish()?;
    drop(players);
    let strip_path = out.join("strip.png");
    strip
        .save_png(&strip_path)
        .map_err(RenderFailure::Internal)?;
    let render_wall_s = render_started.elapsed().as_secs_f64();

    let docs: Vec<serde_json::Value> = takes
        .iter()
        .zip(&job.entrants)
        .map(|(t, e)| {
            let results = vec![t.result.clone()];
            let mut doc = crate::evaluate::report_json(
                job.preset,
                &e.design,
                job.controller,
                &job.settings,
                &results,
                &Summary::of(&results),
            );
            doc["name"] = serde_json::Value::String(t.name.clone());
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
        video,
        strip: strip_path,
        episode_json,
        frames,
        episode_wall_s,
        render_wall_s,
        ms_per_frame: 1000.0 * render_wall_s / (frames * takes.len()) as f64,
        results: takes.into_iter().map(|t| t.result).collect(),
    })
}
