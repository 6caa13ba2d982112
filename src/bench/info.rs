//! `dexco bench --info-per-cpu DIR`: how much a paired comparison learns per CPU-second, by episode length and
//! MPPI sample count, on a known-better pair of hands (the paper's hand against the baseline).
//!
//! For each (object, seed) pair of set10's ten objects it runs the baseline and the paper's hand at the settings'
//! sample count K and at K/2, and the paper's hand at K once more with its controller seed offset (no common
//! random numbers). Each episode runs the longest length; the shorter lengths are its prefixes, which are the
//! shorter episodes to the bit (nothing an episode does before its last step depends on its length; test
//! `a_prefix_of_a_longer_episode_is_the_shorter_episode`). CPU time is the process's (user + system, all
//! threads) with one rollout thread, read at each prefix. Every finished episode is appended to
//! `DIR/episodes.csv` at once, so a killed run resumes where it stopped; the table (`DIR/table.csv`, printed as
//! Markdown) is computed from the pairs whose episodes all ran, with 95 % intervals from a bootstrap of whole
//! objects.

use crate::design::Design;
use crate::evaluation::{Episode, Observer};
use crate::metrics::{EpisodeCheckpoint, EpisodeResult, Status};
use crate::scene::{ObjectSpec, Scene};
use crate::settings::{ControllerKind, Settings};
use crate::sim::Sim;
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::io::Write;
use std::ops::ControlFlow;
use std::path::Path;

/// Episode lengths measured (control steps of 0.02 s: 2, 4 and 6 s); the last is the one that runs.
pub const LENGTHS: [usize; 3] = [100, 200, 300];

/// The set10 members measured.
const OBJECTS: usize = 10;

/// What the paper's hand adds to its controller seed when common random numbers are off.
pub const CRN_OFFSET: u64 = 1_000_000;

/// Bootstrap resamples of whole objects per interval.
const RESAMPLES: usize = 4000;

/// The cell every ratio is taken against: default samples, 4 s, with common random numbers.
const REFERENCE_LENGTH: usize = 200;

/// Why the measurement could not run.
#[derive(Debug, thiserror::Error)]
pub enum InfoError {
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{path} line {line}: {problem}")]
    Csv {
        path: String,
        line: usize,
        problem: String,
    },
    #[error(transparent)]
    Object(#[from] crate::scene::ObjectError),
}

/// The three hands an episode runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Hand {
    Baseline,
    Paper,
    /// The paper's hand with its controller seed offset by [`CRN_OFFSET`].
    PaperOffset,
}

impl Hand {
    fn name(self) -> &'static str {
        match self {
            Hand::Baseline => "baseline",
            Hand::Paper => "paper",
            Hand::PaperOffset => "paper_seed_offset",
        }
    }

    fn parse(s: &str) -> Option<Hand> {
        [Hand::Baseline, Hand::Paper, Hand::PaperOffset]
            .into_iter()
            .find(|h| h.name() == s)
    }

    fn design(self) -> Design {
        match self {
            Hand::Baseline => Design::baseline(),
            _ => {
                crate::pipeline::paper_best(&Design::baseline(), &crate::hands::HandSpec::allegro())
            }
        }
    }

    fn controller_seed(self, seed: u64) -> u64 {
        if self == Hand::PaperOffset {
            seed + CRN_OFFSET
        } else {
            seed
        }
    }
}

/// CPU seconds this process has used, all threads (Linux `/proc/self/stat`: utime + stime, in ticks of 1/100 s).
pub fn process_cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // The fields after the command name (which may hold spaces) start at the state, field 3; utime is field 14.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (tick(11) + tick(12)) / 100.0
}

/// One prefix of an episode: the episode of that many control steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prefix {
    /// Control steps of the prefix.
    pub steps: usize,
    /// `ok` unless the episode failed or diverged before the prefix ended.
    pub status: Status,
    /// Whether the object dropped within the prefix.
    pub dropped: bool,
    /// ∫ ω_z dt over the prefix (to the drop, if it dropped).
    pub rotation_z_rad: f64,
    /// CPU seconds from the episode's start to the prefix's end (or to the episode's end, if that came first).
    pub cpu_s: f64,
}

impl Prefix {
    /// The rotation score (a drop counts its rotation only when negative), as [`crate::evaluation::rotation_score`].
    pub fn score(&self) -> f64 {
        if self.dropped {
            self.rotation_z_rad.min(0.0)
        } else {
            self.rotation_z_rad
        }
    }
}

/// Watches an episode and keeps, at each of `lengths`, its rotation so far and the CPU time since it started.
pub struct Prefixes {
    lengths: Vec<usize>,
    cpu0: f64,
    pending: Option<(usize, f64)>,
    seen: Vec<(usize, f64, f64)>,
}

impl Prefixes {
    /// An observer of the prefixes of `lengths` control steps, its CPU clock started now.
    pub fn new(lengths: &[usize]) -> Prefixes {
        Prefixes {
            lengths: lengths.to_vec(),
            cpu0: process_cpu_s(),
            pending: None,
            seen: Vec::new(),
        }
    }

    /// The episodes of `lengths` control steps that `result` (the watched episode's) contains, with the CPU
    /// seconds each took (`total_cpu_s` for the whole episode).
    pub fn of(&self, result: &EpisodeResult, total_cpu_s: f64) -> Vec<Prefix> {
        self.lengths
            .iter()
            .map(|&l| {
                let ended = |status| Prefix {
                    steps: l,
                    status,
                    dropped: result.dropped,
                    rotation_z_rad: result.rotation_z_rad,
                    cpu_s: total_cpu_s,
                };
                if let Some(&(_, rot, cpu)) = self.seen.iter().find(|(s, _, _)| *s == l) {
                    Prefix {
                        steps: l,
                        status: Status::Ok,
                        dropped: false,
                        rotation_z_rad: rot,
                        cpu_s: cpu,
                    }
                } else if result.status == Status::Ok && (result.dropped || result.steps == l) {
                    // Dropped at or before `l` (the episode stopped there), or `l` is the whole episode.
                    ended(Status::Ok)
                } else {
                    ended(if result.status == Status::Ok {
                        Status::Failed
                    } else {
                        result.status
                    })
                }
            })
            .collect()
    }
}

impl Observer for Prefixes {
    fn step(&mut self, steps: usize, _u: &[f64], _sim: &Sim) -> ControlFlow<()> {
        if self.lengths.contains(&steps) {
            self.pending = Some((steps, process_cpu_s() - self.cpu0));
        }
        ControlFlow::Continue(())
    }

    fn checkpoint(&mut self, _done: &[EpisodeResult], make: &dyn Fn() -> EpisodeCheckpoint) {
        if let Some((steps, cpu)) = self.pending.take() {
            self.seen.push((steps, make().rotation, cpu));
        }
    }
}

/// One row of `episodes.csv`: an episode's prefix.
#[derive(Debug, Clone, PartialEq)]
struct Row {
    object: usize,
    seed: u64,
    hand: Hand,
    samples: usize,
    prefix: Prefix,
    /// CPU seconds of building and settling the episode's scene (not in `prefix.cpu_s`).
    scene_cpu_s: f64,
}

const HEADER: &str = "object,seed,hand,controller_seed,samples,steps,status,dropped,rotation_z_rad,score,cpu_s,scene_cpu_s";

fn status_name(s: Status) -> &'static str {
    match s {
        Status::Ok => "ok",
        Status::Diverged => "diverged",
        Status::Failed => "failed",
    }
}

impl Row {
    fn line(&self) -> String {
        let p = &self.prefix;
        format!(
            "set10:{},{},{},{},{},{},{},{},{:.6},{:.6},{:.3},{:.3}",
            self.object,
            self.seed,
            self.hand.name(),
            self.hand.controller_seed(self.seed),
            self.samples,
            p.steps,
            status_name(p.status),
            p.dropped,
            p.rotation_z_rad,
            p.score(),
            p.cpu_s,
            self.scene_cpu_s
        )
    }

    fn parse(line: &str) -> Result<Row, String> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 12 {
            return Err(format!("{} fields, not 12", f.len()));
        }
        let num = |i: usize| {
            f[i].parse::<f64>()
                .map_err(|e| format!("field {}: {e}", i + 1))
        };
        let int = |i: usize| {
            f[i].parse::<u64>()
                .map_err(|e| format!("field {}: {e}", i + 1))
        };
        let object = f[0]
            .strip_prefix("set10:")
            .and_then(|o| o.parse().ok())
            .ok_or("field 1: not a set10 member")?;
        let status = match f[6] {
            "ok" => Status::Ok,
            "diverged" => Status::Diverged,
            "failed" => Status::Failed,
            other => return Err(format!("field 7: status '{other}'")),
        };
        Ok(Row {
            object,
            seed: int(1)?,
            hand: Hand::parse(f[2]).ok_or("field 3: unknown hand")?,
            samples: int(4)? as usize,
            prefix: Prefix {
                steps: int(5)? as usize,
                status,
                dropped: f[7] == "true",
                rotation_z_rad: num(8)?,
                cpu_s: num(10)?,
            },
            scene_cpu_s: num(11)?,
        })
    }
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> InfoError + '_ {
    move |error| InfoError::Io {
        path: path.display().to_string(),
        error,
    }
}

fn read_rows(path: &Path) -> Result<Vec<Row>, InfoError> {
    let text = super::read_if_present(path).map_err(io(path))?;
    text.lines()
        .enumerate()
        .skip(1)
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            Row::parse(l).map_err(|problem| InfoError::Csv {
                path: path.display().to_string(),
                line: i + 1,
                problem,
            })
        })
        .collect()
}

/// The episodes of one pair, in the order they run: both hands at K, the offset paper's hand at K, both at K/2.
fn pair_runs(samples: usize) -> Vec<(Hand, usize)> {
    let half = (samples / 2).max(1);
    vec![
        (Hand::Baseline, samples),
        (Hand::Paper, samples),
        (Hand::PaperOffset, samples),
        (Hand::Baseline, half),
        (Hand::Paper, half),
    ]
}

/// Runs what `DIR/episodes.csv` lacks of seeds `0..seeds` (seed-major: every object with seed 0 first), then
/// writes and prints the table. `settings` are the evaluator's; they run on one rollout thread.
pub fn run(settings: &Settings, dir: &Path, seeds: u64) -> Result<(), InfoError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let csv = dir.join("episodes.csv");
    let mut rows = read_rows(&csv)?;
    let mut settings = settings.clone();
    settings.threads = 1;
    settings.episode.steps = LENGTHS[LENGTHS.len() - 1];
    let k = settings.mppi.samples;
    write_provenance(dir, &settings, seeds, rows.len() / LENGTHS.len())?;
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&csv)
        .map_err(io(&csv))?;
    if rows.is_empty() {
        writeln!(file, "{HEADER}").map_err(io(&csv))?;
    }
    let runs = pair_runs(k);
    let total = seeds as usize * OBJECTS * runs.len();
    for seed in 0..seeds {
        for object in 0..OBJECTS {
            for &(hand, samples) in &runs {
                let done = |r: &Row| {
                    (r.object, r.seed, r.hand, r.samples) == (object, seed, hand, samples)
                };
                if rows.iter().filter(|r| done(r)).count() == LENGTHS.len() {
                    continue;
                }
                let spec = ObjectSpec::named(&format!("set10:{object}"))?;
                let cpu0 = process_cpu_s();
                let built = Scene::build(&hand.design(), &spec);
                let scene_cpu_s = process_cpu_s() - cpu0;
                let mut s = settings.clone();
                s.mppi.samples = samples;
                let prefixes = match &built {
                    Ok(scene) => {
                        let mut watch = Prefixes::new(&LENGTHS);
                        let r = Episode::new(
                            scene,
                            ControllerKind::Mppi,
                            &s,
                            hand.controller_seed(seed),
                        )
                        .run(&mut watch);
                        watch.of(&r, process_cpu_s() - watch.cpu0)
                    }
                    Err(_) => LENGTHS
                        .iter()
                        .map(|&l| Prefix {
                            steps: l,
                            status: Status::Failed,
                            dropped: false,
                            rotation_z_rad: 0.0,
                            cpu_s: 0.0,
                        })
                        .collect(),
                };
                let mut text = String::new();
                for p in prefixes {
                    let row = Row {
                        object,
                        seed,
                        hand,
                        samples,
                        prefix: p,
                        scene_cpu_s,
                    };
                    text += &row.line();
                    text.push('\n');
                    rows.push(row);
                }
                file.write_all(text.as_bytes()).map_err(io(&csv))?;
                file.flush().map_err(io(&csv))?;
                let n = rows.len() / LENGTHS.len();
                let last = &rows[rows.len() - 1].prefix;
                eprintln!(
                    "info-per-cpu: {n}/{total} episodes: set10:{object} seed {seed} {} K={samples}: {:+.3} rad{} in {:.1} CPU-s",
                    hand.name(),
                    last.score(),
                    if last.dropped { " (dropped)" } else { "" },
                    last.cpu_s
                );
            }
        }
    }
    let table = Table::of(&rows, k, seeds);
    let out = dir.join("table.csv");
    std::fs::write(&out, table.csv()).map_err(io(&out))?;
    print!("{}", table.markdown());
    Ok(())
}

/// Writes `DIR/provenance.json`: what is measured, on which evaluator and settings, and every invocation (its
/// command, the binary's commit, the time and load, and how many episodes the CSV held before it), so that
/// episodes added by a resumed run name the binary that made them.
fn write_provenance(
    dir: &Path,
    settings: &Settings,
    seeds: u64,
    episodes_before: usize,
) -> Result<(), InfoError> {
    let path = dir.join("provenance.json");
    let today = crate::run::provenance::EvaluatorRecord::today(crate::settings::Preset::Default);
    let since_epoch = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let mut v = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .filter(|v| v.is_object())
        .unwrap_or_else(|| serde_json::json!({}));
    for (key, value) in [
        (
            "what",
            serde_json::json!(
                "dexco bench --info-per-cpu: the paper's hand − the baseline, rotation score, by episode length and MPPI samples"
            ),
        ),
        ("evaluator", serde_json::json!("default")),
        (
            "evaluator_fingerprint",
            serde_json::json!(today.fingerprint),
        ),
        ("settings", serde_json::json!(settings)),
        (
            "objects",
            serde_json::json!(
                (0..OBJECTS)
                    .map(|o| format!("set10:{o}"))
                    .collect::<Vec<_>>()
            ),
        ),
        ("lengths_steps", serde_json::json!(LENGTHS)),
        ("crn_offset", serde_json::json!(CRN_OFFSET)),
        (
            "cpu_clock",
            serde_json::json!(
                "process user + system time (/proc/self/stat), one rollout thread, episodes one at a time"
            ),
        ),
    ] {
        v[key] = value;
    }
    let invocation = serde_json::json!({
        "command": std::env::args().collect::<Vec<_>>(),
        "commit": crate::run::provenance::build_commit(),
        "seeds": (0..seeds).collect::<Vec<_>>(),
        "unix_s": since_epoch,
        "loadavg": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim(),
        "episodes_in_csv_before": episodes_before,
    });
    match v.get_mut("invocations").and_then(|i| i.as_array_mut()) {
        Some(list) => list.push(invocation),
        None => v["invocations"] = serde_json::json!([invocation]),
    }
    let text = serde_json::to_string_pretty(&v).unwrap_or_default() + "\n";
    std::fs::write(&path, text).map_err(io(&path))
}

/// One comparison's paired differences: per object, per seed, (difference, CPU seconds of both episodes).
type Pairs = BTreeMap<usize, Vec<(f64, f64)>>;

/// The statistics of one cell from its pairs.
#[derive(Debug, Clone, Copy)]
struct Stats {
    effect: f64,
    sd: f64,
    cpu: f64,
    info: f64,
}

impl Stats {
    fn of<'a>(pairs: impl Iterator<Item = &'a (f64, f64)> + Clone) -> Stats {
        let n = pairs.clone().count() as f64;
        let effect = pairs.clone().map(|p| p.0).sum::<f64>() / n;
        let sd = (pairs.clone().map(|p| (p.0 - effect).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let cpu = pairs.map(|p| p.1).sum::<f64>() / n;
        Stats {
            effect,
            sd,
            cpu,
            info: (effect / sd).powi(2) / cpu,
        }
    }
}

/// The paired comparison with common random numbers: both hands at the same (object, seed).
const CRN: &str = "paper − baseline, CRN";
/// Without: the paper's hand's controller seed offset by [`CRN_OFFSET`].
const OFFSET: &str = "no CRN: paper's seed offset";
/// Without: the paper's hand on seed s against the baseline on the object's next seed (no extra episodes).
const CROSSED: &str = "no CRN: seeds crossed";

/// A measured cell: its comparison, samples, length, pairs and statistics with intervals.
struct Cell {
    comparison: &'static str,
    samples: usize,
    steps: usize,
    pairs: Pairs,
}

/// The table of every cell.
struct Table {
    cells: Vec<Cell>,
    /// Index of the reference cell in `cells`.
    reference: usize,
}

impl Table {
    fn of(rows: &[Row], k: usize, seeds: u64) -> Table {
        let score = |hand: Hand, samples: usize, steps: usize, object: usize, seed: u64| {
            rows.iter()
                .find(|r| {
                    (r.hand, r.samples, r.prefix.steps, r.object, r.seed)
                        == (hand, samples, steps, object, seed)
                })
                .filter(|r| r.prefix.status == Status::Ok)
                .map(|r| (r.prefix.score(), r.prefix.cpu_s))
        };
        let mut cells = Vec::new();
        let half = (k / 2).max(1);
        // With `crossed` the baseline runs the object's next seed: the two hands' streams are independent, as
        // with the offset, at no extra episodes.
        let comparisons = [
            (CRN, Hand::Paper, k, false),
            (CRN, Hand::Paper, half, false),
            (OFFSET, Hand::PaperOffset, k, false),
            (CROSSED, Hand::Paper, k, true),
            (CROSSED, Hand::Paper, half, true),
        ];
        for (comparison, other, samples, crossed) in comparisons {
            if crossed && seeds < 2 {
                continue;
            }
            for steps in LENGTHS {
                let mut pairs = Pairs::new();
                for object in 0..OBJECTS {
                    for seed in 0..seeds {
                        if let (Some(a), Some(b)) = (
                            score(other, samples, steps, object, seed),
                            score(
                                Hand::Baseline,
                                samples,
                                steps,
                                object,
                                if crossed { (seed + 1) % seeds } else { seed },
                            ),
                        ) {
                            pairs
                                .entry(object)
                                .or_default()
                                .push((a.0 - b.0, a.1 + b.1));
                        }
                    }
                }
                cells.push(Cell {
                    comparison,
                    samples,
                    steps,
                    pairs,
                });
            }
        }
        let reference = cells
            .iter()
            .position(|c| c.samples == k && c.steps == REFERENCE_LENGTH)
            .unwrap_or(0);
        Table { cells, reference }
    }

    /// Each cell's statistics, then per resample of whole objects (the same objects for every cell, so that the
    /// ratios to the reference see what the cells share) the statistics and the ratio of information per
    /// CPU-second to the reference cell's.
    fn bootstrap(&self) -> Vec<(Stats, [Vec<f64>; 5])> {
        let objects: Vec<usize> = (0..OBJECTS)
            .filter(|o| self.cells.iter().all(|c| c.pairs.contains_key(o)))
            .collect();
        let stats_of = |c: &Cell, draw: &[usize]| {
            Stats::of(
                draw.iter()
                    .flat_map(|o| c.pairs[o].iter())
                    .collect::<Vec<_>>()
                    .into_iter(),
            )
        };
        let full: Vec<Stats> = self.cells.iter().map(|c| stats_of(c, &objects)).collect();
        let mut boot: Vec<[Vec<f64>; 5]> = self.cells.iter().map(|_| Default::default()).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        if objects.len() >= 2 {
            for _ in 0..RESAMPLES {
                let draw: Vec<usize> = (0..objects.len())
                    .map(|_| objects[rng.random_range(0..objects.len())])
                    .collect();
                let s: Vec<Stats> = self.cells.iter().map(|c| stats_of(c, &draw)).collect();
                for (b, x) in boot.iter_mut().zip(&s) {
                    for (v, y) in b.iter_mut().zip([
                        x.effect,
                        x.sd,
                        x.cpu,
                        x.info,
                        x.info / s[self.reference].info,
                    ]) {
                        v.push(y);
                    }
                }
            }
        }
        full.into_iter().zip(boot).collect()
    }

    fn rows(&self) -> Vec<[String; 15]> {
        let ci = |v: &[f64]| {
            let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            v.sort_by(f64::total_cmp);
            if v.is_empty() {
                return (f64::NAN, f64::NAN);
            }
            let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
            (at(0.025), at(0.975))
        };
        let boot = self.bootstrap();
        let reference = boot[self.reference].0.info;
        self.cells
            .iter()
            .zip(&boot)
            .map(|(c, (s, b))| {
                let n: usize = c.pairs.values().map(Vec::len).sum();
                let [e, sd, cpu, info, rel] = [&b[0], &b[1], &b[2], &b[3], &b[4]].map(|v| ci(v));
                [
                    c.comparison.to_string(),
                    c.samples.to_string(),
                    format!("{}", c.steps as f64 * 0.02),
                    format!("{n} ({} objects)", c.pairs.len()),
                    format!("{:+.3} [{:+.3}, {:+.3}]", s.effect, e.0, e.1),
                    format!("{:.3} [{:.3}, {:.3}]", s.sd, sd.0, sd.1),
                    format!("{:.2}", (s.effect / s.sd).powi(2)),
                    format!("{:.1} [{:.1}, {:.1}]", s.cpu, cpu.0, cpu.1),
                    format!("{:.4}", s.info),
                    format!("[{:.4}, {:.4}]", info.0, info.1),
                    format!("{:.2}", s.info / reference),
                    format!("[{:.2}, {:.2}]", rel.0, rel.1),
                    format!("{:.0}", pairs_for_power(s.effect / s.sd)),
                    format!("{:.3}", components(&c.pairs).0),
                    format!("{:.3}", components(&c.pairs).1),
                ]
            })
            .collect()
    }

    fn csv(&self) -> String {
        let mut out = String::from(
            "comparison,samples,episode_s,pairs,effect_rad,sd_rad,effect_over_sd_squared,cpu_s_per_pair,info_per_cpu_s,info_per_cpu_s_ci95,relative_to_reference,relative_ci95,pairs_for_80pct_power,object_var_rad2,within_var_rad2\n",
        );
        for r in self.rows() {
            out += &r
                .iter()
                .map(|f| format!("\"{f}\""))
                .collect::<Vec<_>>()
                .join(",");
            out.push('\n');
        }
        out
    }

    fn markdown(&self) -> String {
        let mut out = String::from(
            "| comparison | K | episode (s) | pairs | effect (rad) [95 %] | sd (rad) [95 %] | (effect/sd)² | CPU-s per pair [95 %] | (effect/sd)² per CPU-s | [95 %] | × the 4 s, default-K cell | [95 %] | pairs for 80 % power | object var (rad²) | within var (rad²) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for r in self.rows() {
            out += &format!("| {} |\n", r.join(" | "));
        }
        out
    }
}

/// The one-way analysis of variance of the differences by object: (object component, within-object component),
/// rad². The object component is the variance of the objects' means less what the within-object spread puts
/// there (negative when the objects' means spread less than the pairs would alone).
fn components(pairs: &Pairs) -> (f64, f64) {
    let mean = |v: &[(f64, f64)]| v.iter().map(|p| p.0).sum::<f64>() / v.len() as f64;
    let multi: Vec<&Vec<(f64, f64)>> = pairs.values().filter(|v| v.len() >= 2).collect();
    let within = multi
        .iter()
        .map(|v| {
            let m = mean(v);
            v.iter().map(|p| (p.0 - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64
        })
        .sum::<f64>()
        / multi.len() as f64;
    let means: Vec<f64> = pairs.values().map(|v| mean(v)).collect();
    let g = means.len() as f64;
    let grand = means.iter().sum::<f64>() / g;
    let between = means.iter().map(|m| (m - grand).powi(2)).sum::<f64>() / (g - 1.0);
    let per_object = pairs.values().map(Vec::len).sum::<usize>() as f64 / g;
    (between - within / per_object, within)
}

/// Pairs a paired two-sided test at 5 % needs for 80 % power at standardised effect `d` (normal approximation,
/// (z₀.₉₇₅ + z₀.₈)² / d²).
fn pairs_for_power(d: f64) -> f64 {
    (1.959_964 + 0.841_621_f64).powi(2) / (d * d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::Unobserved;

    /// The shorter lengths are read off the longest episode: that is sound only if an episode's first steps do
    /// not depend on how long it is.
    #[test]
    fn a_prefix_of_a_longer_episode_is_the_shorter_episode() {
        let scene =
            Scene::build(&Design::baseline(), &ObjectSpec::named("set10:2").unwrap()).unwrap();
        let mut s = Settings {
            threads: 1,
            ..Settings::default()
        };
        (s.mppi.samples, s.mppi.horizon) = (4, 10);
        s.episode.steps = 24;
        let mut watch = Prefixes::new(&[8, 24]);
        let long = Episode::new(&scene, ControllerKind::Mppi, &s, 3).run(&mut watch);
        let prefixes = watch.of(&long, 0.0);
        s.episode.steps = 8;
        let short = Episode::new(&scene, ControllerKind::Mppi, &s, 3).run(&mut Unobserved);
        assert_eq!((short.status, long.status), (Status::Ok, Status::Ok));
        assert!(!short.dropped && !prefixes[0].dropped);
        assert!(short.rotation_z_rad != 0.0 && short.rotation_z_rad != long.rotation_z_rad);
        assert_eq!(
            prefixes[0].rotation_z_rad.to_bits(),
            short.rotation_z_rad.to_bits()
        );
        assert_eq!(
            prefixes[1].rotation_z_rad.to_bits(),
            long.rotation_z_rad.to_bits()
        );
    }

    #[test]
    fn rows_read_back_as_written() {
        let row = Row {
            object: 7,
            seed: 1,
            hand: Hand::PaperOffset,
            samples: 10,
            prefix: Prefix {
                steps: 200,
                status: Status::Ok,
                dropped: true,
                rotation_z_rad: 0.25,
                cpu_s: 3.5,
            },
            scene_cpu_s: 0.125,
        };
        assert_eq!(Row::parse(&row.line()).unwrap(), row);
        assert!(row.line().contains(",1000001,"));
        assert_eq!(row.prefix.score(), 0.0);
    }
}
