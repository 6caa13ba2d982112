//! Progress of long work: a bar per stage on a terminal (done/total, rate, ETA), one line per finished item
//! when the output is not a terminal (a log file, CI), where a bar would print nothing or garbage; and the
//! control steps of an evaluation's episodes, drawn alike.

use crate::metrics::EpisodeResult;
use std::io::IsTerminal;
use std::ops::ControlFlow;
use std::sync::Mutex;
use std::time::Instant;

/// A bar's style: `template` (indicatif's), drawn with `=>`.
fn bar_style(template: &str) -> indicatif::ProgressStyle {
    indicatif::ProgressStyle::with_template(template)
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> ")
}

/// One stage's progress, shared by the threads that finish its items.
pub struct Stage {
    name: String,
    total: u64,
    bar: Option<indicatif::ProgressBar>,
    /// (done, message) for the line-per-item mode.
    state: Mutex<(u64, String)>,
    started: Instant,
}

impl Stage {
    /// A stage of `total` items (`unit` names them in the output: "evaluations"). A bar when stderr is a
    /// terminal, lines on stdout otherwise.
    pub fn new(total: usize, name: &str, unit: &str) -> Stage {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(bar_style(&format!(
                "{name} [{{bar:25}}] {{pos}}/{{len}} {unit}, {{msg}}, {{per_sec}}, ETA {{eta}}"
            )));
            b
        });
        Stage {
            name: name.trim().to_string(),
            total: total as u64,
            bar,
            state: Mutex::new((0, String::new())),
            started: Instant::now(),
        }
    }

    /// Whether this stage draws a bar (stderr is a terminal).
    pub fn is_bar(&self) -> bool {
        self.bar.is_some()
    }

    /// Sets the text shown beside the count (e.g. the best score so far).
    pub fn set_message(&self, msg: impl Into<String>) {
        let msg = msg.into();
        if let Some(b) = &self.bar {
            b.set_message(msg.clone());
        }
        self.state.lock().unwrap_or_else(|e| e.into_inner()).1 = msg;
    }

    /// `n` more items finished.
    pub fn inc(&self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
            return;
        }
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.0 += n;
        println!("{}", self.line(s.0, &s.1));
    }

    /// The line printed for an item in line mode.
    pub fn line(&self, done: u64, msg: &str) -> String {
        let elapsed = self.started.elapsed().as_secs_f64();
        let rate = done as f64 / elapsed.max(1e-9);
        let eta = if rate > 0.0 {
            format!("{:.0} s", self.total.saturating_sub(done) as f64 / rate)
        } else {
            "?".into()
        };
        let msg = if msg.is_empty() {
            String::new()
        } else {
            format!(", {msg}")
        };
        format!(
            "{}: {done}/{} done{msg}, {:.2}/s, ETA {eta}",
            self.name, self.total, rate
        )
    }

    /// Removes the bar (a no-op in line mode).
    pub fn finish_and_clear(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// The progress of an evaluation's episodes in control steps, as an [`Observer`](crate::evaluation::Observer)
/// of its job: a bar on a terminal (the episode under way, steps done of all, rate, ETA); off a terminal, where
/// there is no bar (a batch job's log), a line on stderr at most every `line_every_s` seconds of an episode.
pub struct EpisodeProgress {
    bar: indicatif::ProgressBar,
    /// Control steps per episode.
    steps: u64,
    episodes: usize,
    line_every_s: f64,
    /// The episode under way: its index, object and seed.
    at: (usize, String, u64),
    last_line: Instant,
}

impl EpisodeProgress {
    /// The progress of `episodes` episodes of `steps` control steps each.
    pub fn new(episodes: usize, steps: usize, line_every_s: f64) -> EpisodeProgress {
        let bar = indicatif::ProgressBar::new(episodes as u64 * steps as u64);
        bar.set_style(bar_style(
            "{msg} [{bar:30}] {pos}/{len} control steps, {per_sec}, ETA {eta}",
        ));
        EpisodeProgress {
            bar,
            steps: steps as u64,
            episodes,
            line_every_s,
            at: (0, String::new(), 0),
            last_line: Instant::now(),
        }
    }

    /// Removes the bar.
    pub fn finish_and_clear(&self) {
        self.bar.finish_and_clear();
    }
}

impl crate::evaluation::Observer for EpisodeProgress {
    fn episode(&mut self, index: usize, object: &str, seed: u64, from_step: usize) {
        self.bar.set_message(format!("{object} seed {seed}"));
        self.bar
            .set_position(index as u64 * self.steps + from_step as u64);
        // The rate and ETA count only the work this run does, not the steps taken up from a checkpoint.
        self.bar.reset_eta();
        self.at = (index, object.to_owned(), seed);
        self.last_line = Instant::now();
    }

    fn step(&mut self, t: usize, _u: &[f64], _sim: &crate::sim::Sim) -> ControlFlow<()> {
        let (index, object, seed) = &self.at;
        self.bar.set_position(*index as u64 * self.steps + t as u64);
        if self.bar.is_hidden() && self.last_line.elapsed().as_secs_f64() >= self.line_every_s {
            eprintln!(
                "{object} seed {seed}: control step {t}/{} (episode {} of {})",
                self.steps,
                index + 1,
                self.episodes
            );
            self.last_line = Instant::now();
        }
        ControlFlow::Continue(())
    }

    fn finished(&mut self, _done: &[EpisodeResult]) -> ControlFlow<()> {
        self.bar.set_position((self.at.0 as u64 + 1) * self.steps);
        ControlFlow::Continue(())
    }
}
