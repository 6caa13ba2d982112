//! The hand a run was made on: a file hand's hash recorded in the run's store, so that a resume or a worker on
//! another hand file is refused.

use crate::hands::HandSpec;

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
    /// The run's store could not be read or written.
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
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

/// The hand file's hash a run's store recorded, if any.
fn recorded_hash(store: &crate::store::Store) -> Result<Option<String>, RunHandError> {
    Ok(store
        .meta(HAND_META)?
        .and_then(|v| v.as_str().map(String::from)))
}

/// Records the hand of a run in its store (a file hand's hash), or refuses a resume on another hand file.
pub fn record(store: &crate::store::Store, hand: &HandSpec) -> Result<(), RunHandError> {
    match recorded_hash(store)? {
        Some(had) if had != hand.hash => Err(RunHandError::AnotherHandFile {
            had,
            name: hand.name.clone(),
            hash: hand.hash.clone(),
        }),
        Some(_) => Ok(()),
        None if hand.is_generated() => Ok(()),
        None => Ok(store.set_meta(HAND_META, &serde_json::Value::String(hand.hash.clone()))?),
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
