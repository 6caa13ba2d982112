//! Progress of long work: a bar per stage on a terminal (done/total, rate, ETA), one line per finished item
//! when the output is not a terminal (a log file, CI), where a bar would print nothing or garbage.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::Instant;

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
            b.set_style(
                indicatif::ProgressStyle::with_template(&format!(
                    "{name} [{{bar:25}}] {{pos}}/{{len}} {unit}, {{msg}}, {{per_sec}}, ETA {{eta}}"
                ))
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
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
