//! The run protocol: what a stored evaluation row is for. Each row names its search ([`SearchId`]: the stage
//! that wrote it and what it evaluated there), the controller it runs ([`ControllerJob`]) and the objective it is
//! scored by ([`Objective`]). The stages write these, the store maps them to and from its text columns, and the
//! results, report and figures read them back, so the compiler checks a row's meaning from end to end.
//!
//! The stored text of every name is written here once ([`SearchId`]'s `Display`) and parsed here once
//! (`FromStr`); a name this module does not know is an error, never a row silently left out.

use crate::design::{FingerName, Param};
use crate::settings::{ControllerKind, Settings};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A stored name this module does not know.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    #[error("unknown search '{0}'")]
    Search(String),
    #[error("unknown objective '{0}'")]
    Objective(String),
    #[error("unknown candidate source '{0}'")]
    Source(String),
}

/// The name a controller has in stored search names and rows (`mppi`, `dial`; also its serde text).
pub fn controller_name(kind: ControllerKind) -> &'static str {
    match kind {
        ControllerKind::Mppi => "mppi",
        ControllerKind::Dial => "dial",
    }
}

fn controller_of(name: &str) -> Option<ControllerKind> {
    [ControllerKind::Mppi, ControllerKind::Dial]
        .into_iter()
        .find(|&k| controller_name(k) == name)
}

/// Whether a parameter is studied over the friction objects (its stage-1 search and confirmation, and their
/// baselines).
pub fn is_friction(p: Param) -> bool {
    matches!(p, Param::TipFriction | Param::LinkFriction)
}

/// What a stage-1 search (or its confirmation race) evaluates: a baseline, or one parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stage1Of {
    /// The baseline on the search (or confirmation) objects: `baseline`.
    Baseline,
    /// The baseline on the friction objects: `baseline-friction`.
    BaselineFriction,
    /// One parameter swept alone (its pick, in a confirmation): the parameter's name.
    Param(Param),
}

impl Stage1Of {
    /// The baseline a parameter's search is paired with: the friction parameters' over the friction objects.
    pub fn baseline_of(p: Param) -> Stage1Of {
        if is_friction(p) {
            Stage1Of::BaselineFriction
        } else {
            Stage1Of::Baseline
        }
    }

    fn text(self) -> String {
        match self {
            Stage1Of::Baseline => "baseline".into(),
            Stage1Of::BaselineFriction => "baseline-friction".into(),
            Stage1Of::Param(p) => p.name(),
        }
    }

    fn parse(s: &str) -> Option<Stage1Of> {
        match s {
            "baseline" => Some(Stage1Of::Baseline),
            "baseline-friction" => Some(Stage1Of::BaselineFriction),
            _ => Param::parse(s).ok().map(Stage1Of::Param),
        }
    }
}

/// A known design that challenges the baseline in the choice: the paper's published hand or the `--start` one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum KnownHand {
    Paper,
    Start,
}

impl KnownHand {
    /// Its name in stored search names and candidate sources (`paper`, `start`).
    pub fn name(self) -> &'static str {
        match self {
            KnownHand::Paper => "paper",
            KnownHand::Start => "start",
        }
    }

    fn parse(s: &str) -> Option<KnownHand> {
        [KnownHand::Paper, KnownHand::Start]
            .into_iter()
            .find(|k| k.name() == s)
    }
}

/// An arm of the race that chooses the best design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RaceArm {
    /// The incumbent: `baseline`.
    Baseline,
    /// A known design: `paper`, `start`.
    Known(KnownHand),
    /// An active parameter's stage-1 pick: `stage1-<param>`.
    Stage1(Param),
    /// Stage 2's `k`-th design by posterior mean: `stage2-<k>`.
    Stage2(usize),
}

/// An arm of the confirmation before races (`confirm2/…`), written by older dexco and only read back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Confirm2Arm {
    Baseline,
    Candidate,
    Stage1Pick,
}

impl Confirm2Arm {
    const ALL: [Confirm2Arm; 3] = [
        Confirm2Arm::Baseline,
        Confirm2Arm::Candidate,
        Confirm2Arm::Stage1Pick,
    ];

    fn name(self) -> &'static str {
        match self {
            Confirm2Arm::Baseline => "baseline",
            Confirm2Arm::Candidate => "candidate",
            Confirm2Arm::Stage1Pick => "stage1-pick",
        }
    }
}

/// A hand of stage 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stage3Hand {
    /// The chosen design.
    Best,
    Baseline,
    /// The paper's published hand (the reference).
    Paper,
    /// The search's own best: the best race candidate that is not a known design (the paper's hand, the
    /// `--start` design), judged whatever the race chose (runs before it have no such rows).
    SearchBest,
}

impl Stage3Hand {
    /// Every hand, in the order stage 3 runs them.
    pub const ALL: [Stage3Hand; 4] = [
        Stage3Hand::Best,
        Stage3Hand::Baseline,
        Stage3Hand::Paper,
        Stage3Hand::SearchBest,
    ];

    /// Its name in stored search names and tables (`best`, `baseline`, `paper`, `search-best`).
    pub fn name(self) -> &'static str {
        match self {
            Stage3Hand::Best => "best",
            Stage3Hand::Baseline => "baseline",
            Stage3Hand::Paper => "paper",
            Stage3Hand::SearchBest => "search-best",
        }
    }

    fn parse(s: &str) -> Option<Stage3Hand> {
        Stage3Hand::ALL.into_iter().find(|h| h.name() == s)
    }
}

/// The search a stored row belongs to. Its stored text is its `Display` (`stage1/kp`, `stage2`,
/// `stage3/best/dial`, …), which `FromStr` reads back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub enum SearchId {
    /// Stage 1: `stage1/baseline`, `stage1/baseline-friction`, `stage1/<param>`.
    Stage1(Stage1Of),
    /// Stage 1's confirmation races on fresh pairs: `confirm1/baseline`, `confirm1/baseline-friction`,
    /// `confirm1/<param>`.
    Confirm1(Stage1Of),
    /// Stage 2's joint search: `stage2`.
    Stage2,
    /// The baseline on stage 2's pairs: `stage2/baseline`.
    Stage2Baseline,
    /// The race that chooses the best design: `race2/<arm>`.
    Race2(RaceArm),
    /// The confirmation before races (older runs): `confirm2/<arm>`.
    Confirm2(Confirm2Arm),
    /// The damping × friction grid (the paper's Fig. 1): `grid/damping-friction`.
    Grid,
    /// One finger's fingertip-length sweep (the paper's Fig. 4): `fingertips/tip_length_scale.<finger>`.
    Fingertips(FingerName),
    /// Stage 3: a hand under a controller on the held-out pairs: `stage3/<hand>/<controller>`.
    Stage3 {
        hand: Stage3Hand,
        controller: ControllerKind,
    },
    /// The store round-trip benchmark's trivial rows: `bench` (also an empty row's search).
    #[default]
    Bench,
}

impl SearchId {
    /// Stage 3's search of `hand` under `controller`.
    pub fn stage3(hand: Stage3Hand, controller: ControllerKind) -> SearchId {
        SearchId::Stage3 { hand, controller }
    }

    /// A parameter's stage-1 search (a fingertip of one finger is also swept by [`SearchId::Fingertips`]).
    pub fn stage1(p: Param) -> SearchId {
        SearchId::Stage1(Stage1Of::Param(p))
    }

    /// The meta key under which the evaluation at step `step` of this search keeps its progress while it runs.
    pub fn checkpoint_key(self, step: i64) -> String {
        format!("{}{step}", self.checkpoint_prefix())
    }

    /// What the checkpoint keys of every step of this search begin with.
    pub fn checkpoint_prefix(self) -> String {
        format!("checkpoint {self}#")
    }

    /// The meta key under which the search's dimensions are stored when its first row is written.
    pub fn dimensions_key(self) -> String {
        format!("dimensions {self}")
    }
}

impl fmt::Display for SearchId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            SearchId::Stage1(of) => write!(f, "stage1/{}", of.text()),
            SearchId::Confirm1(of) => write!(f, "confirm1/{}", of.text()),
            SearchId::Stage2 => f.write_str("stage2"),
            SearchId::Stage2Baseline => f.write_str("stage2/baseline"),
            SearchId::Race2(RaceArm::Baseline) => f.write_str("race2/baseline"),
            SearchId::Race2(RaceArm::Known(k)) => write!(f, "race2/{}", k.name()),
            SearchId::Race2(RaceArm::Stage1(p)) => write!(f, "race2/stage1-{}", p.name()),
            SearchId::Race2(RaceArm::Stage2(k)) => write!(f, "race2/stage2-{k}"),
            SearchId::Confirm2(arm) => write!(f, "confirm2/{}", arm.name()),
            SearchId::Grid => f.write_str("grid/damping-friction"),
            SearchId::Fingertips(finger) => {
                write!(f, "fingertips/{}", Param::TipLengthScale(finger).name())
            }
            SearchId::Stage3 { hand, controller } => {
                write!(f, "stage3/{}/{}", hand.name(), controller_name(controller))
            }
            SearchId::Bench => f.write_str("bench"),
        }
    }
}

impl FromStr for SearchId {
    type Err = ProtocolError;

    fn from_str(s: &str) -> Result<SearchId, ProtocolError> {
        let id = match s.split_once('/') {
            None => match s {
                "stage2" => Some(SearchId::Stage2),
                "bench" => Some(SearchId::Bench),
                _ => None,
            },
            Some(parts) => parts_of(parts),
        };
        // Only the very text `Display` writes (no `race2/stage2-01` for `race2/stage2-1`): one name per search.
        id.filter(|id| id.to_string() == s)
            .ok_or_else(|| ProtocolError::Search(s.to_string()))
    }
}

/// A search name `<head>/<rest>`.
fn parts_of(parts: (&str, &str)) -> Option<SearchId> {
    match parts {
        ("stage2", "baseline") => Some(SearchId::Stage2Baseline),
        ("grid", "damping-friction") => Some(SearchId::Grid),
        ("stage1", of) => Stage1Of::parse(of).map(SearchId::Stage1),
        ("confirm1", of) => Stage1Of::parse(of).map(SearchId::Confirm1),
        ("race2", "baseline") => Some(SearchId::Race2(RaceArm::Baseline)),
        ("race2", arm) => race_arm(arm).map(SearchId::Race2),
        ("confirm2", arm) => Confirm2Arm::ALL
            .into_iter()
            .find(|a| a.name() == arm)
            .map(SearchId::Confirm2),
        ("fingertips", p) => match Param::parse(p) {
            Ok(Param::TipLengthScale(finger)) => Some(SearchId::Fingertips(finger)),
            _ => None,
        },
        ("stage3", cell) => cell.split_once('/').and_then(|(hand, ctrl)| {
            Some(SearchId::stage3(
                Stage3Hand::parse(hand)?,
                controller_of(ctrl)?,
            ))
        }),
        _ => None,
    }
}

fn race_arm(arm: &str) -> Option<RaceArm> {
    if let Some(p) = arm.strip_prefix("stage1-") {
        return Param::parse(p).ok().map(RaceArm::Stage1);
    }
    if let Some(k) = arm.strip_prefix("stage2-") {
        return k.parse().ok().map(RaceArm::Stage2);
    }
    KnownHand::parse(arm).map(RaceArm::Known)
}

/// Where a candidate of the choice came from (stored in meta `choice` as its `Display`: empty for stage 2,
/// `known/paper`, `known/start` or `stage1/<param>`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CandidateSource {
    /// One of stage 2's top designs.
    #[default]
    Stage2,
    /// A known design.
    Known(KnownHand),
    /// An active parameter's stage-1 pick.
    Stage1(Param),
}

impl CandidateSource {
    /// Whether it is stage 2 (stored as no `source` at all).
    pub fn is_stage2(&self) -> bool {
        *self == CandidateSource::Stage2
    }
}

impl fmt::Display for CandidateSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            CandidateSource::Stage2 => Ok(()),
            CandidateSource::Known(k) => write!(f, "known/{}", k.name()),
            CandidateSource::Stage1(p) => write!(f, "stage1/{}", p.name()),
        }
    }
}

impl FromStr for CandidateSource {
    type Err = ProtocolError;

    fn from_str(s: &str) -> Result<CandidateSource, ProtocolError> {
        let source = match s.split_once('/') {
            None if s.is_empty() => Some(CandidateSource::Stage2),
            Some(("known", k)) => KnownHand::parse(k).map(CandidateSource::Known),
            Some(("stage1", p)) => Param::parse(p).ok().map(CandidateSource::Stage1),
            _ => None,
        };
        source.ok_or_else(|| ProtocolError::Source(s.to_string()))
    }
}

/// Serde as the stored text of `Display`/`FromStr`.
macro_rules! serde_as_text {
    ($t:ty) => {
        impl Serialize for $t {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.collect_str(self)
            }
        }

        impl<'de> Deserialize<'de> for $t {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<$t, D::Error> {
                let text = String::deserialize(d)?;
                text.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}

serde_as_text!(SearchId);
serde_as_text!(CandidateSource);

/// What dexco's searches maximise. Default: the rotation score, every preset's objective.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// The episode return (the reward's sum): dominated by the contact and fingertip-distance terms, so long
    /// fingertips earn it without turning the object more (docs/method.md, "Why rotation is the default objective").
    Return,
    /// The rotation score: signed rotation about z (rad); a dropped episode counts its rotation only when it
    /// is negative (so dropping never pays, and turning the wrong way before a drop still costs).
    #[default]
    Rotation,
}

impl Objective {
    /// The name stored with every evaluation.
    pub fn name(self) -> &'static str {
        match self {
            Objective::Return => "return",
            Objective::Rotation => "rotation",
        }
    }
}

impl fmt::Display for Objective {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Objective {
    type Err = ProtocolError;

    /// The objective a stored name stands for (the inverse of [`Objective::name`]).
    fn from_str(name: &str) -> Result<Objective, ProtocolError> {
        [Objective::Return, Objective::Rotation]
            .into_iter()
            .find(|o| o.name() == name)
            .ok_or_else(|| ProtocolError::Objective(name.to_string()))
    }
}

/// The controller a row is evaluated with: which one, and everything it needs (`settings.threads` aside: the
/// rollout threads do not change results, so they are not stored, and two jobs that differ only in them are
/// equal).
///
/// Stored as `{"name", "settings", "steps", "plan", "full"}`: `full` is the whole [`Settings`] without
/// `threads`, from which the rest (the controller's own settings, the episode's steps, the planning model) are
/// copies kept for a reader of the table; only `name` and `full` are read back.
#[derive(Debug, Clone)]
pub struct ControllerJob {
    pub kind: ControllerKind,
    pub settings: Settings,
}

/// MPPI at the default settings (an empty row's).
impl Default for ControllerJob {
    fn default() -> ControllerJob {
        ControllerJob {
            kind: ControllerKind::Mppi,
            settings: Settings::default(),
        }
    }
}

impl ControllerJob {
    /// The stored JSON (object keys in sorted order, as `serde_json` maps keep them).
    pub fn to_value(&self) -> serde_json::Value {
        let s = &self.settings;
        let mut full = serde_json::to_value(s).unwrap_or_default();
        if let Some(m) = full.as_object_mut() {
            m.remove("threads");
        }
        let own = match self.kind {
            ControllerKind::Mppi => serde_json::to_value(&s.mppi),
            ControllerKind::Dial => serde_json::to_value(&s.dial),
        }
        .unwrap_or_default();
        serde_json::json!({"name": controller_name(self.kind), "settings": own,
            "steps": s.episode.steps, "plan": s.plan, "full": full})
    }
}

/// Equal when stored alike (the rollout threads aside).
impl PartialEq for ControllerJob {
    fn eq(&self, other: &ControllerJob) -> bool {
        self.to_value() == other.to_value()
    }
}

impl Serialize for ControllerJob {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_value().serialize(s)
    }
}

impl<'de> Deserialize<'de> for ControllerJob {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<ControllerJob, D::Error> {
        #[derive(Deserialize)]
        struct Stored {
            name: ControllerKind,
            full: Settings,
        }
        let Stored { name, full } = Stored::deserialize(d)?;
        Ok(ControllerJob {
            kind: name,
            settings: full,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every kind of search, with each parameterised one at a few values.
    fn every_search() -> Vec<SearchId> {
        let mut all = vec![
            SearchId::Stage2,
            SearchId::Stage2Baseline,
            SearchId::Grid,
            SearchId::Bench,
            SearchId::Race2(RaceArm::Baseline),
            SearchId::Race2(RaceArm::Stage2(0)),
            SearchId::Race2(RaceArm::Stage2(12)),
        ];
        for of in [Stage1Of::Baseline, Stage1Of::BaselineFriction]
            .into_iter()
            .chain(Param::all().into_iter().map(Stage1Of::Param))
        {
            all.extend([SearchId::Stage1(of), SearchId::Confirm1(of)]);
        }
        all.extend(
            Param::all()
                .into_iter()
                .map(|p| SearchId::Race2(RaceArm::Stage1(p))),
        );
        all.extend(
            [KnownHand::Paper, KnownHand::Start].map(|k| SearchId::Race2(RaceArm::Known(k))),
        );
        all.extend(Confirm2Arm::ALL.map(SearchId::Confirm2));
        all.extend(
            crate::design::DesignSpace::allegro()
                .fingers
                .into_iter()
                .map(SearchId::Fingertips),
        );
        for hand in Stage3Hand::ALL {
            for c in [ControllerKind::Mppi, ControllerKind::Dial] {
                all.push(SearchId::stage3(hand, c));
            }
        }
        all
    }

    #[test]
    fn every_search_name_reads_back_as_itself_and_names_are_distinct() {
        let all = every_search();
        let mut names = std::collections::BTreeSet::new();
        for id in &all {
            let text = id.to_string();
            assert_eq!(text.parse::<SearchId>(), Ok(*id), "{text}");
            assert!(names.insert(text.clone()), "{text} twice");
            let json = serde_json::to_value(id).unwrap();
            assert_eq!(json, serde_json::Value::String(text));
            assert_eq!(serde_json::from_value::<SearchId>(json).unwrap(), *id);
        }
        // The names stored runs hold, as they were written before the names were typed.
        for (id, text) in [
            (SearchId::stage1(Param::Kp), "stage1/kp"),
            (
                SearchId::Stage1(Stage1Of::BaselineFriction),
                "stage1/baseline-friction",
            ),
            (
                SearchId::Confirm1(Stage1Of::Param(Param::TipLengthScaleAll)),
                "confirm1/tip_length_scale",
            ),
            (SearchId::Race2(RaceArm::Stage2(2)), "race2/stage2-2"),
            (
                SearchId::Race2(RaceArm::Stage1(Param::JointDamping)),
                "race2/stage1-joint_damping",
            ),
            (
                SearchId::Race2(RaceArm::Known(KnownHand::Paper)),
                "race2/paper",
            ),
            (
                SearchId::Fingertips(FingerName::new("th")),
                "fingertips/tip_length_scale.th",
            ),
            (
                SearchId::stage3(Stage3Hand::Best, ControllerKind::Dial),
                "stage3/best/dial",
            ),
            (
                SearchId::Confirm2(Confirm2Arm::Stage1Pick),
                "confirm2/stage1-pick",
            ),
        ] {
            assert_eq!(id.to_string(), text);
        }
        assert_eq!(
            SearchId::stage3(Stage3Hand::Baseline, ControllerKind::Dial).checkpoint_key(3),
            "checkpoint stage3/baseline/dial#3"
        );
    }

    #[test]
    fn unknown_or_malformed_search_names_are_errors() {
        for bad in [
            "",
            "stage1",
            "stage1/",
            "stage1/speed",
            "stage1/kp/x",
            "stage2/",
            "stage2/kp",
            "stage3/best",
            "stage3/best/pid",
            "stage3/worst/mppi",
            "stage3/best/mppi/x",
            "race2/stage2-",
            "race2/stage2-x",
            "race2/stage2--1",
            "race2/stage2-+1",
            "race2/stage2-01",
            "race2/stage1-speed",
            "race2/best",
            "confirm2/other",
            "fingertips/kp",
            "fingertips/tip_length_scale",
            "grid",
            "fig1",
            "Stage2",
            " stage2",
            "work",
        ] {
            assert_eq!(
                bad.parse::<SearchId>(),
                Err(ProtocolError::Search(bad.to_string())),
                "{bad:?}"
            );
        }
        assert!(serde_json::from_value::<SearchId>(serde_json::json!("stage9")).is_err());
    }

    #[test]
    fn candidate_sources_and_objectives_read_back_and_unknown_ones_are_errors() {
        let mut sources = vec![
            CandidateSource::Stage2,
            CandidateSource::Known(KnownHand::Paper),
            CandidateSource::Known(KnownHand::Start),
        ];
        sources.extend(Param::all().into_iter().map(CandidateSource::Stage1));
        for s in sources {
            assert_eq!(s.to_string().parse::<CandidateSource>(), Ok(s));
        }
        assert_eq!(
            CandidateSource::Stage1(Param::JointDamping).to_string(),
            "stage1/joint_damping"
        );
        for bad in ["known/other", "stage1/speed", "stage2", "known"] {
            assert_eq!(
                bad.parse::<CandidateSource>(),
                Err(ProtocolError::Source(bad.into()))
            );
        }
        for o in [Objective::Return, Objective::Rotation] {
            assert_eq!(o.name().parse::<Objective>(), Ok(o));
        }
        assert_eq!(
            "speed".parse::<Objective>(),
            Err(ProtocolError::Objective("speed".into()))
        );
        assert_eq!(
            "speed".parse::<Objective>().unwrap_err().to_string(),
            "unknown objective 'speed'"
        );
    }

    #[test]
    fn a_controller_job_stores_its_settings_without_threads_and_reads_back_equal() {
        let mut settings = Settings::default();
        settings.mppi.samples = 3;
        settings.threads = 7;
        let job = ControllerJob {
            kind: ControllerKind::Dial,
            settings: settings.clone(),
        };
        let v = job.to_value();
        assert_eq!(v["name"], "dial");
        assert_eq!(v["full"]["mppi"]["samples"], 3);
        assert!(v["full"].get("threads").is_none());
        let back: ControllerJob = serde_json::from_str(&v.to_string()).unwrap();
        assert_eq!(back, job);
        assert_eq!(back.kind, ControllerKind::Dial);
        assert_eq!(serde_json::to_string(&back).unwrap(), v.to_string());
        // Other threads: the same job; another setting: another job.
        settings.threads = 1;
        let one = ControllerJob {
            kind: ControllerKind::Dial,
            settings: settings.clone(),
        };
        assert_eq!(one, job);
        settings.mppi.samples = 4;
        assert_ne!(
            ControllerJob {
                kind: ControllerKind::Dial,
                settings
            },
            job
        );
        assert!(serde_json::from_str::<ControllerJob>(r#"{"name": "pid", "full": {}}"#).is_err());
    }
}
