//! The hand a run was made on: a file hand's hash and paths recorded in the run's store, so that a resume or a
//! worker on another hand file is refused, and a worker given no hand loads the study's.

use crate::hands::{HandError, HandSource, HandSpec};
use std::path::{Path, PathBuf};

/// A hand that does not fit the run it is given to.
#[derive(Debug, thiserror::Error)]
pub enum RunHandError {
    /// The run was begun on another hand file.
    #[error(
        "this run was begun on another hand file (sha256 {had}); hand {name} has sha256 {hash}: resuming with another hand is refused"
    )]
    AnotherHandFile {
        had: String,
        name: String,
        hash: String,
    },
    /// A worker was given another hand than the study's file.
    #[error(
        "the study runs on a hand file with sha256 {had}, not on hand {name} (sha256 {hash}): give its --hand"
    )]
    NotTheStudysHand {
        had: String,
        name: String,
        hash: String,
    },
    /// A worker was given a file hand for a study on the built-in hand.
    #[error("the study runs on the built-in Allegro hand, not on hand {name}")]
    StudyOnAllegro { name: String },
    /// The hand file the study recorded cannot be loaded on this machine.
    #[error(
        "the study's hand {} (sha256 {hash}) cannot be loaded here: {problem}; pass --hand with where the study's hand file is on this machine",
        .path.display()
    )]
    RecordedHandUnusable {
        path: PathBuf,
        hash: String,
        problem: String,
    },
    /// The hand file at the path the study recorded is another file now.
    #[error(
        "the study's hand {} has sha256 {now} now, not the study's {hash}; pass --hand with where the study's hand file is on this machine",
        .path.display()
    )]
    RecordedHandChanged {
        path: PathBuf,
        hash: String,
        now: String,
    },
    /// A worker with no `--study` on a store where a study runs on a hand file.
    #[error(
        "study '{study}' runs on a hand file: a worker serves one hand, so start it with --study {study} (a worker without --study serves only studies on the built-in hand)"
    )]
    StudyNeedsItsWorker { study: String },
    /// The run's store could not be read or written, or a hand entry it holds does not read.
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    /// The hand a run's config names cannot be loaded.
    #[error(transparent)]
    Hand(#[from] HandError),
}

impl RunHandError {
    /// Whether the user's input caused it (exit code 2), not the store.
    pub fn is_input(&self) -> bool {
        match self {
            RunHandError::Store(e) => e.is_input(),
            _ => true,
        }
    }
}

/// The store key of the hand file's hash.
const HAND_META: &str = "hand_sha256";
/// The store key of the hand's MJCF file, an absolute canonical path (a store from before it has only the hash).
const PATH_META: &str = "hand_path";
/// The store key of the hand's mapping file, an absolute canonical path.
const MAP_META: &str = "hand_map_path";

/// The text a run's store recorded under `key`, if any: an error naming the key when what is stored there is
/// not a text (an entry that does not read is not taken for none, which would make a file hand's run look like
/// one on the built-in hand).
fn recorded(store: &crate::store::Store, key: &str) -> Result<Option<String>, RunHandError> {
    Ok(store.meta_as::<String>(key)?)
}

/// The hand file's hash a run's store recorded, if any.
fn recorded_hash(store: &crate::store::Store) -> Result<Option<String>, RunHandError> {
    recorded(store, HAND_META)
}

/// `path` absolute and canonical, so that a worker started in another directory finds it; as absolute as it
/// gets if it cannot be resolved.
fn canonical(path: &Path) -> PathBuf {
    std::fs::canonicalize(path)
        .or_else(|_| std::path::absolute(path))
        .unwrap_or_else(|_| path.to_path_buf())
}

/// Records where a file hand's MJCF and mapping are, unless the store has these paths already.
fn record_paths(store: &crate::store::Store, hand: &HandSpec) -> Result<(), RunHandError> {
    let HandSource::File(file) = &hand.source else {
        return Ok(());
    };
    for (key, path) in [(PATH_META, &file.path), (MAP_META, &file.map_path)] {
        // A path that is not UTF-8 cannot go into the store's JSON; its workers need --hand.
        let Some(path) = canonical(path).to_str().map(String::from) else {
            continue;
        };
        if recorded(store, key)?.as_deref() != Some(&path) {
            store.set_meta(key, &serde_json::Value::String(path))?;
        }
    }
    Ok(())
}

/// Records the hand of a run in its store (a file hand's hash and its files' paths), or refuses a resume on
/// another hand file. A resume on the same file records where it is now (a store from before the paths gets
/// them; a moved file is found there).
pub fn record(store: &crate::store::Store, hand: &HandSpec) -> Result<(), RunHandError> {
    match recorded_hash(store)? {
        Some(had) if had != hand.hash => Err(RunHandError::AnotherHandFile {
            had,
            name: hand.name.clone(),
            hash: hand.hash.clone(),
        }),
        Some(_) => record_paths(store, hand),
        None if hand.is_generated() => Ok(()),
        None => {
            record_paths(store, hand)?;
            Ok(store.set_meta(HAND_META, &serde_json::Value::String(hand.hash.clone()))?)
        }
    }
}

/// The paths of a file hand's MJCF and mapping a run's store recorded, if it recorded them.
pub fn recorded_paths(
    store: &crate::store::Store,
) -> Result<Option<(PathBuf, PathBuf)>, RunHandError> {
    Ok(
        match (recorded(store, PATH_META)?, recorded(store, MAP_META)?) {
            (Some(path), Some(map)) => Some((path.into(), map.into())),
            _ => None,
        },
    )
}

/// The study's hand, loaded from the paths its store recorded and checked against its hash: for a worker given
/// no `--hand`. `None` when the study is on the built-in hand, or its store recorded only the hash (a worker
/// then needs `--hand`).
pub fn recorded_hand(store: &crate::store::Store) -> Result<Option<HandSpec>, RunHandError> {
    let Some(hash) = recorded_hash(store)? else {
        return Ok(None);
    };
    let Some((path, map)) = recorded_paths(store)? else {
        return Ok(None);
    };
    let hand = HandSpec::from_file(&path, Some(&map)).map_err(|e| {
        let problem = match e {
            HandError::Bad { problem, .. } => problem,
            HandError::Mapping {
                path: map, problem, ..
            } => format!("its mapping {}: {problem}", map.display()),
        };
        RunHandError::RecordedHandUnusable {
            path: path.clone(),
            hash: hash.clone(),
            problem: crate::design::printable(&problem),
        }
    })?;
    if hand.hash != hash {
        return Err(RunHandError::RecordedHandChanged {
            path,
            hash,
            now: hand.hash,
        });
    }
    Ok(Some(hand))
}

/// The run's hand in one line, for its report: the file and hash its store recorded, or the built-in hand.
pub fn line(store: &crate::store::Store) -> Result<String, RunHandError> {
    Ok(match (recorded_hash(store)?, recorded_paths(store)?) {
        (None, _) => "Hand: the built-in Allegro hand.".into(),
        (Some(hash), Some((path, _))) => format!("Hand: {} (sha256 {hash}).", path.display()),
        (Some(hash), None) => format!("Hand: a hand file with sha256 {hash}."),
    })
}

/// The hand of a finished or stopped run, for its report: the file its store recorded when that still loads
/// with the recorded hash, else the config's `hand` and `hand_map` (relative paths from here), else the
/// built-in hand. A hand entry of the store that does not read is an error, not a reason to fall back.
pub fn run_hand(
    store: &crate::store::Store,
    configured: (Option<&std::path::Path>, Option<&std::path::Path>),
) -> Result<std::sync::Arc<HandSpec>, RunHandError> {
    match recorded_hand(store) {
        Ok(Some(hand)) => Ok(std::sync::Arc::new(hand)),
        Err(RunHandError::Store(e)) => Err(RunHandError::Store(e)),
        _ => Ok(crate::hands::load(configured.0, configured.1)?),
    }
}

/// Refuses a worker that serves every study of a shared store (no `--study`) when one of them runs on a hand
/// file: the worker has one hand, and a row of that study would be evaluated on another.
pub fn refuse_mixed_hands(store: &crate::store::Store) -> Result<(), RunHandError> {
    if !store.study().is_empty() || !store.is_shared() {
        return Ok(());
    }
    match store.any_study_with(HAND_META)? {
        Some(study) => Err(RunHandError::StudyNeedsItsWorker { study }),
        None => Ok(()),
    }
}

/// Checks that `hand` is the hand a run's store recorded ([`record`]), without recording anything: for a
/// worker joining a study.
pub fn verify(store: &crate::store::Store, hand: &HandSpec) -> Result<(), RunHandError> {
    match recorded_hash(store)? {
        Some(h) if h == hand.hash => Ok(()),
        None if hand.is_generated() => Ok(()),
        Some(had) => Err(RunHandError::NotTheStudysHand {
            had,
            name: hand.name.clone(),
            hash: hand.hash.clone(),
        }),
        None => Err(RunHandError::StudyOnAllegro {
            name: hand.name.clone(),
        }),
    }
}
