//! Closed sets of names (a job's task and options, the backends): one macro that gives each its enum,
//! its names, the noun messages use, `Display`, `FromStr` and serde as the name, so that the names
//! a grid, the CLI, the schema and the job file accept are the enum's and nowhere else.

/// A name that is none of a closed set's: what it is called, the name given, and the known ones.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {noun} \"{text}\" (known: {known})", known = .known.join(", "))]
pub struct UnknownChoice {
    pub noun: &'static str,
    pub text: String,
    pub known: &'static [&'static str],
}

/// A closed set of names: the enum, its names in the job file (`NAMES`, in
/// declaration order), what messages call a value (`NOUN`), `name()`, `Display` and `FromStr`, and
/// serde as the name — with the same message as the schema's check for a name it does not know.
macro_rules! choices {
    ($(#[$meta:meta])* $ty:ident, $noun:literal { $($(#[$vmeta:meta])* $variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $ty { $($(#[$vmeta])* $variant),+ }

        impl $ty {
            pub const ALL: &'static [$ty] = &[$($ty::$variant),+];
            pub const NAMES: &'static [&'static str] = &[$($text),+];
            pub const NOUN: &'static str = $noun;
            pub const fn name(self) -> &'static str {
                match self { $($ty::$variant => $text),+ }
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.pad(self.name())
            }
        }

        impl std::str::FromStr for $ty {
            type Err = $crate::choices::UnknownChoice;
            fn from_str(text: &str) -> Result<$ty, $crate::choices::UnknownChoice> {
                $ty::ALL.iter().copied().find(|v| v.name() == text)
                    .ok_or_else(|| $crate::choices::UnknownChoice { noun: $noun, text: text.to_string(), known: $ty::NAMES })
            }
        }

        impl serde::Serialize for $ty {
            fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                serializer.serialize_str(self.name())
            }
        }

        impl<'de> serde::Deserialize<'de> for $ty {
            fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<$ty, D::Error> {
                <String as serde::Deserialize>::deserialize(deserializer)?.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}

pub(crate) use choices;
