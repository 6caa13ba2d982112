//! The codesign config's values that cannot hold what a run cannot use: counts in their range, lists that are
//! not empty, object names that name an object. Each is checked as it is deserialised, so a config holding
//! another cannot be built, and the error is the value's problem alone: the config reader puts the key's path
//! before it (`'stage1.samples': 0 is out of range [1, 100000]`).
//!
//! Each serialises exactly as the plain value it wraps (a number, a list, a string), so that the TOML of a config
//! (and the pinned text a stored run is compared with on resume) is what it was before these types existed.

use crate::scene::{ObjectError, ObjectSpec};
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::ops::Deref;

/// A whole number in `[LO, HI]`, checked when the config is read, so that a config holding another cannot be
/// built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "usize", into = "usize")]
pub struct Count<const LO: usize, const HI: usize>(usize);

impl<const LO: usize, const HI: usize> Count<LO, HI> {
    /// `n`, which must be in range (for the presets' own values).
    pub const fn of(n: usize) -> Self {
        assert!(LO <= n && n <= HI, "count out of range");
        Count(n)
    }

    /// `n`, or the nearer end of the range when it is outside (for a default taken from the machine, such as
    /// its core count).
    pub const fn saturating(n: usize) -> Self {
        Count(if n < LO {
            LO
        } else if n > HI {
            HI
        } else {
            n
        })
    }

    /// The number.
    pub fn get(self) -> usize {
        self.0
    }
}

/// A count outside its range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{value} is out of range [{lo}, {hi}]")]
pub struct CountError {
    pub value: usize,
    pub lo: usize,
    pub hi: usize,
}

impl<const LO: usize, const HI: usize> TryFrom<usize> for Count<LO, HI> {
    type Error = CountError;
    fn try_from(value: usize) -> Result<Self, CountError> {
        if (LO..=HI).contains(&value) {
            Ok(Count(value))
        } else {
            Err(CountError {
                value,
                lo: LO,
                hi: HI,
            })
        }
    }
}

impl<const LO: usize, const HI: usize> From<Count<LO, HI>> for usize {
    fn from(c: Count<LO, HI>) -> usize {
        c.0
    }
}

/// A list with at least one element; it derefs to the slice. Reading an empty one fails with
/// [`EmptyList`]'s message.
#[derive(Clone, PartialEq, Eq)]
pub struct NonEmpty<T>(Vec<T>);

/// An empty list where one is needed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("must not be empty")]
pub struct EmptyList;

impl<T> NonEmpty<T> {
    /// `items`, which must not be empty (for the presets' own lists).
    pub fn of(items: Vec<T>) -> Self {
        assert!(!items.is_empty(), "list must not be empty");
        NonEmpty(items)
    }

    /// The first element, which is always there.
    pub fn first(&self) -> &T {
        &self.0[0]
    }
}

impl<T> TryFrom<Vec<T>> for NonEmpty<T> {
    type Error = EmptyList;
    fn try_from(items: Vec<T>) -> Result<Self, EmptyList> {
        if items.is_empty() {
            Err(EmptyList)
        } else {
            Ok(NonEmpty(items))
        }
    }
}

impl<T> Deref for NonEmpty<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.0
    }
}

impl<'a, T> IntoIterator for &'a NonEmpty<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

/// As the list: the report prints lists of objects and seeds with `{:?}`.
impl<T: fmt::Debug> fmt::Debug for NonEmpty<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl<T: Serialize> Serialize for NonEmpty<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for NonEmpty<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        NonEmpty::try_from(Vec::<T>::deserialize(d)?).map_err(D::Error::custom)
    }
}

/// An object's name as the config gives it (`set10:3`, `cube:edge=0.055,mass=0.1`), read only when
/// [`ObjectSpec::named`] accepts it. It stays the text that was written, not the spec, because the spec's own
/// name may differ (a custom object's is trimmed) and the text is what the config's TOML and the stored rows
/// hold.
#[derive(Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ObjectName(String);

impl ObjectName {
    /// `name`, which must name an object (for the presets' own names).
    pub fn of(name: &str) -> Self {
        match ObjectName::try_from(name.to_string()) {
            Ok(o) => o,
            Err(e) => panic!("{e}"),
        }
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl TryFrom<String> for ObjectName {
    type Error = ObjectError;
    fn try_from(name: String) -> Result<Self, ObjectError> {
        ObjectSpec::named(&name)?;
        Ok(ObjectName(name))
    }
}

impl Deref for ObjectName {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl From<ObjectName> for String {
    fn from(o: ObjectName) -> String {
        o.0
    }
}

impl fmt::Display for ObjectName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// As the string (quoted): the report prints lists of objects with `{:?}`.
impl fmt::Debug for ObjectName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl Serialize for ObjectName {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.0)
    }
}

impl<'de> Deserialize<'de> for ObjectName {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        ObjectName::try_from(String::deserialize(d)?).map_err(D::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Deserialize, Serialize)]
    struct Lists {
        objects: NonEmpty<ObjectName>,
        seeds: NonEmpty<u64>,
        steps: Count<1, 10>,
    }

    fn read(text: &str) -> Result<Lists, String> {
        let value: toml::Value = text.parse::<toml::Table>().unwrap().into();
        serde_path_to_error::deserialize(value).map_err(|e| {
            let at = e.path().to_string();
            format!("'{at}': {}", e.into_inner().message().trim())
        })
    }

    #[test]
    fn each_value_serialises_as_the_plain_value_it_wraps() {
        let text = "objects = [\" cube:edge=0.06\", \"set10:2\"]\nseeds = [0, 1]\nsteps = 3\n";
        let lists = read(text).unwrap();
        assert_eq!(
            toml::to_string(&lists).unwrap(),
            "objects = [\" cube:edge=0.06\", \"set10:2\"]\nseeds = [0, 1]\nsteps = 3\n"
        );
        assert_eq!(
            format!("{:?}", lists.objects),
            r#"[" cube:edge=0.06", "set10:2"]"#
        );
        assert_eq!(format!("{:?}", lists.seeds), "[0, 1]");
        assert_eq!((lists.seeds.first(), lists.seeds.len()), (&0, 2));
    }

    #[test]
    fn a_bad_value_fails_with_its_key_and_problem() {
        let ok = "seeds = [0]\nsteps = 1\n";
        let e = read(&format!("objects = []\n{ok}")).unwrap_err();
        assert_eq!(e, "'objects': must not be empty");
        let e = read(&format!("objects = [\"set10:1\", \"ball\"]\n{ok}")).unwrap_err();
        assert!(e.starts_with("'objects[1]': unknown object 'ball'"), "{e}");
        let e = read("objects = [\"cube\"]\nseeds = [0]\nsteps = 11\n").unwrap_err();
        assert_eq!(e, "'steps': 11 is out of range [1, 10]");
        assert_eq!(Count::<1, 256>::saturating(0).get(), 1);
        assert_eq!(Count::<1, 256>::saturating(300).get(), 256);
    }
}
