//! Progress of long work: a bar per stage on a terminal (done/total, rate, ETA), one line per finished item
//! when the output is not a terminal (a log file, CI), where a bar would print nothing or garbage; and the
//! control steps of an evaluation's episodes, drawn alike.

use crate::metrics::EpisodeResult;
use std::io::IsTerminal;
use std::ops::ControlFlow;
use std::time::Instant;

/// A bar's style: `template` (indicatif's), drawn with `=>`.
fn bar_style(template: &str) -> indicatif::ProgressStyle {
    indicatif::ProgressStyle::with_template(template)
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> ")
}

/// One stage's progress as the command line draws it: a bar on a terminal, a line per finished item off one.
/// Items found done (a resumed run's) are shown but do not count in the rate and ETA: they cost no time now.
pub struct Stage {
    name: String,
    total: u64,
    bar: Option<indicatif::ProgressBar>,
    /// The items found done so far.
    taken_up: u64,
    started: Instant,
}

impl Stage {
    /// A stage of `total` items (`unit` names them in the output: "evaluations"). A bar when stderr is a
    /// terminal, lines on stdout otherwise.
    pub fn new(total: usize, name: &str, unit: &str) -> Stage {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(bar_style(&format!(
                "{name:<7} [{{bar:25}}] {{pos}}/{{len}} {unit}, {{msg}}, {{per_sec}}, ETA {{eta}}"
            )));
            b
        });
        Stage {
            name: name.trim().to_string(),
            total: total as u64,
            bar,
            taken_up: 0,
            started: Instant::now(),
        }
    }

    /// Whether this stage draws a bar (stderr is a terminal).
    pub fn is_bar(&self) -> bool {
        self.bar.is_some()
    }

    /// `done` items are finished, `taken_up` of them found done; `msg` is shown beside the count (the best score
    /// so far).
    pub fn show(&mut self, done: usize, taken_up: usize, msg: &str) {
        let (done, taken_up) = (done as u64, taken_up as u64);
        let fresh_taken_up = taken_up != self.taken_up;
        self.taken_up = taken_up;
        match &self.bar {
            Some(b) => {
                b.set_message(msg.to_owned());
                b.set_position(done);
                if fresh_taken_up {
                    // The rate and ETA count only the work this run does.
                    b.reset_eta();
                }
            }
            None => println!("{}", self.line(done, msg)),
        }
    }

    /// A line of the account while the stage is drawn: above the bar, or on its own off a terminal.
    pub fn println(&self, line: &str) {
        match &self.bar {
            Some(b) => b.println(line),
            None => println!("{line}"),
        }
    }

    /// The line printed for an item in line mode.
    pub fn line(&self, done: u64, msg: &str) -> String {
        let elapsed = self.started.elapsed().as_secs_f64();
        let ran = done.saturating_sub(self.taken_up);
        let rate = ran as f64 / elapsed.max(1e-9);
        let eta = if rate > 0.0 {
            format!("{:.0} s", self.total.saturating_sub(done) as f64 / rate)
        } else {
            "?".into()
        };
        let taken = if self.taken_up > 0 {
            format!(" ({} taken up from the store)", self.taken_up)
        } else {
            String::new()
        };
        let msg = if msg.is_empty() {
            String::new()
        } else {
            format!(", {msg}")
        };
        format!(
            "{}: {done}/{} done{taken}{msg}, {:.2}/s, ETA {eta}",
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
