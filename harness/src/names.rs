//! Named enums: fieldless enums whose variants each have one command-line / config / JSON name.
//!
//! [`named_enum!`](crate::named_enum) writes, from one line per variant, the enum with the usual
//! derives, `ALL` (every variant in declaration order), `name()`, `Display`, `FromStr` and serde
//! (as the name), so the name of a variant is written once. Unknown names are an [`UnknownName`]
//! (or the enum's own error type, built from one).

/// A name that is not one of an enum's names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {kind} {given:?} (expected {})", expected_list(.expected))]
pub struct UnknownName {
    /// What was being named (`method`, `environment`...).
    pub kind: &'static str,
    /// The name given.
    pub given: String,
    /// The valid names.
    pub expected: &'static [&'static str],
}

/// `a, b or c`.
fn expected_list(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => (*one).to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// Declares a named enum (see the [module docs](crate::names)):
///
/// ```
/// harness::named_enum! {
///     /// A colour.
///     pub enum Colour("colour") {
///         /// Red.
///         Red = "red",
///         /// Dark blue.
///         DarkBlue = "dark-blue",
///     }
/// }
/// assert_eq!("dark-blue".parse::<Colour>(), Ok(Colour::DarkBlue));
/// assert_eq!(Colour::ALL, [Colour::Red, Colour::DarkBlue]);
/// assert_eq!(serde_json::to_string(&Colour::Red).unwrap(), "\"red\"");
/// let err = "green".parse::<Colour>().unwrap_err().to_string();
/// assert_eq!(err, "unknown colour \"green\" (expected red or dark-blue)");
/// ```
///
/// `pub enum Name("kind", ErrorType) { .. }` makes `FromStr` return `ErrorType`, which must
/// implement `From<UnknownName>`.
#[macro_export]
macro_rules! named_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident($kind:literal) {
            $( $(#[$vmeta:meta])* $variant:ident = $text:literal ),+ $(,)?
        }
    ) => {
        $crate::named_enum! {
            $(#[$meta])*
            $vis enum $name($kind, $crate::names::UnknownName) {
                $( $(#[$vmeta])* $variant = $text ),+
            }
        }
    };
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident($kind:literal, $err:ty) {
            $( $(#[$vmeta:meta])* $variant:ident = $text:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        $vis enum $name {
            $( $(#[$vmeta])* $variant ),+
        }

        impl $name {
            /// Every variant, in declaration order.
            pub const ALL: [$name; [$($text),+].len()] = [$($name::$variant),+];
            /// Every name, in declaration order.
            pub const NAMES: [&'static str; [$($text),+].len()] = [$($text),+];

            /// The command-line / config / JSON name.
            pub fn name(self) -> &'static str {
                match self {
                    $( $name::$variant => $text ),+
                }
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl ::std::str::FromStr for $name {
            type Err = $err;
            fn from_str(s: &str) -> ::std::result::Result<Self, Self::Err> {
                $name::ALL
                    .into_iter()
                    .find(|v| v.name() == s)
                    .ok_or_else(|| {
                        <$err>::from($crate::names::UnknownName {
                            kind: $kind,
                            given: s.to_string(),
                            expected: &$name::NAMES,
                        })
                    })
            }
        }

        impl ::serde::Serialize for $name {
            fn serialize<S: ::serde::Serializer>(&self, s: S) -> ::std::result::Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }

        impl<'de> ::serde::Deserialize<'de> for $name {
            fn deserialize<D: ::serde::Deserializer<'de>>(d: D) -> ::std::result::Result<Self, D::Error> {
                let s = <::std::string::String as ::serde::Deserialize>::deserialize(d)?;
                s.parse::<$name>().map_err(::serde::de::Error::custom)
            }
        }
    };
}
