//! The key table: every key of the estimator's and the vehicle's configuration defined once —
//! name, unit, range, default and a one-line doc — by the [`section!`](crate::section) macro,
//! which writes the section's struct (serde, defaults) and its table together. Validation, `trolley
//! tune`'s keys, the configuration table of `docs/cli.md` and the comments of the shipped
//! `deploy/config/*.toml` all come from the tables (after PX4's `module.yaml`).

use crate::config::InvalidSetting;

/// A value as the key table shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value<'a> {
    /// A number.
    Number(f64),
    /// A whole number.
    Integer(i64),
    /// A switch.
    Bool(bool),
    /// A list of numbers.
    Numbers(&'a [f64]),
    /// A 3 × 3 matrix, by rows.
    Matrix(&'a [[f64; 3]; 3]),
    /// An enumerated setting, as spelled in the file.
    Name(&'static str),
    /// An optional key left unset.
    Unset,
}

impl Value<'_> {
    /// The value as TOML writes it.
    pub fn toml(&self) -> String {
        match self {
            Value::Number(v) => number(*v),
            Value::Integer(v) => v.to_string(),
            Value::Bool(v) => v.to_string(),
            Value::Numbers(v) => list(v),
            Value::Matrix(m) => format!(
                "[{}]",
                m.iter().map(|r| list(r)).collect::<Vec<_>>().join(", ")
            ),
            Value::Name(n) => format!("\"{n}\""),
            Value::Unset => String::new(),
        }
    }

    /// Every number in the value (none for switches, names and unset keys).
    fn numbers(&self) -> Vec<f64> {
        match self {
            Value::Number(v) => vec![*v],
            Value::Integer(v) => vec![*v as f64],
            Value::Numbers(v) => v.to_vec(),
            Value::Matrix(m) => m.iter().flatten().copied().collect(),
            Value::Bool(_) | Value::Name(_) | Value::Unset => Vec::new(),
        }
    }
}

/// A number as TOML writes it: a float always has a point or an exponent.
fn number(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains(['.', 'e', 'n', 'i']) {
        s
    } else {
        format!("{s}.0")
    }
}

fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|x| number(*x)).collect::<Vec<_>>().join(", ")
    )
}

/// What a key's type shows the table, and whether `trolley tune` can move it.
pub trait KeyValue {
    /// The value.
    fn value(&self) -> Value<'_>;
    /// The number to tune, for scalar number keys.
    fn number_mut(&mut self) -> Option<&mut f64> {
        None
    }
}

impl KeyValue for f64 {
    fn value(&self) -> Value<'_> {
        Value::Number(*self)
    }
    fn number_mut(&mut self) -> Option<&mut f64> {
        Some(self)
    }
}

impl KeyValue for bool {
    fn value(&self) -> Value<'_> {
        Value::Bool(*self)
    }
}

impl KeyValue for u8 {
    fn value(&self) -> Value<'_> {
        Value::Integer(*self as i64)
    }
}

impl<const N: usize> KeyValue for [f64; N] {
    fn value(&self) -> Value<'_> {
        Value::Numbers(self)
    }
}

impl KeyValue for [[f64; 3]; 3] {
    fn value(&self) -> Value<'_> {
        Value::Matrix(self)
    }
}

impl KeyValue for Option<f64> {
    fn value(&self) -> Value<'_> {
        self.map_or(Value::Unset, Value::Number)
    }
}

/// Where a key's value may lie (every element of a list or matrix). Non-finite numbers are
/// always refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Range {
    /// Any value of the type (switches, enumerated settings).
    Any,
    /// A number above zero.
    Positive,
    /// `lo ..= hi`.
    Within(f64, f64),
    /// Above `lo`, at most `hi`: `(lo, hi]`.
    Above(f64, f64),
    /// `lo < v < hi`.
    Between(f64, f64),
    /// A 3 × 3 matrix near the identity: the diagonal within the first range, the rest within
    /// the second.
    NearIdentity((f64, f64), (f64, f64)),
}

impl Range {
    /// Whether `v` (element `k` of a `len`-element value) lies in the range.
    fn admits(&self, v: f64, k: usize) -> bool {
        v.is_finite()
            && match *self {
                Range::Any => true,
                Range::Positive => v > 0.0,
                Range::Within(lo, hi) => (lo..=hi).contains(&v),
                Range::Above(lo, hi) => v > lo && v <= hi,
                Range::Between(lo, hi) => v > lo && v < hi,
                Range::NearIdentity(d, o) => {
                    let (lo, hi) = if k.is_multiple_of(4) { d } else { o };
                    (lo..=hi).contains(&v)
                }
            }
    }

    /// The range as the docs write it ("" for [`Range::Any`]).
    pub fn describe(&self, k: Option<usize>) -> String {
        match *self {
            Range::Any => String::new(),
            Range::Positive => "> 0".into(),
            Range::Within(lo, hi) => format!("{} … {}", short(lo), short(hi)),
            Range::Above(lo, hi) => format!("> {}, ≤ {}", short(lo), short(hi)),
            Range::Between(lo, hi) => format!("> {}, < {}", short(lo), short(hi)),
            Range::NearIdentity(d, o) => match k {
                Some(k) if !k.is_multiple_of(4) => format!("{} … {}", short(o.0), short(o.1)),
                Some(_) => format!("{} … {}", short(d.0), short(d.1)),
                None => format!(
                    "diagonal {} … {}, others {} … {}",
                    short(d.0),
                    short(d.1),
                    short(o.0),
                    short(o.1)
                ),
            },
        }
    }
}

/// A bound as a person writes it (`0.1`, `1e-12`, `3600`, `−10`).
fn short(v: f64) -> String {
    let s = format!("{v}");
    let s = if s.len() > 8 { format!("{v:e}") } else { s };
    s.replace('-', "−")
}

/// One key of a section `S`.
pub struct Key<S> {
    /// The key's name in its section.
    pub name: &'static str,
    /// Unit ("1" for a ratio, "" for switches and names).
    pub unit: &'static str,
    /// Where its value may lie.
    pub range: Range,
    /// What it is, one line.
    pub doc: &'static str,
    /// Its flat name in `[estimator]` before the sections (still read, with a warning).
    pub legacy: Option<&'static str>,
    /// Its value in `S`.
    pub value: fn(&S) -> Value<'_>,
    /// Its number in `S`, for the scalar number keys `trolley tune` may move.
    pub number: fn(&mut S) -> Option<&mut f64>,
}

/// A configuration section defined by [`section!`](crate::section): its path and its keys.
pub trait Section: Default + 'static {
    /// Dotted path of the section in the file (`estimator.ins`).
    const PATH: &'static str;
    /// What the section is, one line.
    const DOC: &'static str;
    /// Its keys, in the file's order.
    const KEYS: &'static [Key<Self>];

    /// Checks every key against its range; the error names `PATH.key` (and the element of a
    /// list).
    fn check_ranges(&self) -> Result<(), InvalidSetting> {
        for k in Self::KEYS {
            let v = (k.value)(self);
            let numbers = v.numbers();
            for (i, x) in numbers.iter().enumerate() {
                if !k.range.admits(*x, i) {
                    let at = match v {
                        Value::Numbers(_) => format!("[{i}]"),
                        Value::Matrix(_) => format!("[{}][{}]", i / 3, i % 3),
                        _ => String::new(),
                    };
                    let key = format!("{}.{}", Self::PATH, k.name);
                    let unit = if k.unit.is_empty() || k.unit == "1" {
                        String::new()
                    } else {
                        format!(" {}", k.unit)
                    };
                    return Err(InvalidSetting::new(
                        key.clone(),
                        format!(
                            "{key}{at} = {x}: must be {}{unit}",
                            match k.range {
                                Range::Positive => "a positive number".to_string(),
                                r => format!("within {}", r.describe(Some(i))),
                            }
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// A key of any section, as the whole table lists it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    /// Dotted path of the section.
    pub section: &'static str,
    /// The section's doc.
    pub section_doc: &'static str,
    /// The key.
    pub name: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// Range, as the docs write it.
    pub range: String,
    /// The default, as TOML writes it ("" for an optional key without one).
    pub default: String,
    /// The value in the configuration the rows were made from, as TOML writes it.
    pub value: String,
    /// Doc, one line.
    pub doc: String,
    /// Its flat `[estimator]` name before the sections.
    pub legacy: Option<&'static str>,
}

impl Row {
    /// The dotted key.
    pub fn path(&self) -> String {
        format!("{}.{}", self.section, self.name)
    }
}

/// The rows of section `s`: its values, and its defaults beside them.
pub fn rows<S: Section>(s: &S) -> Vec<Row> {
    let d = S::default();
    S::KEYS
        .iter()
        .map(|k| Row {
            section: S::PATH,
            section_doc: S::DOC.trim(),
            name: k.name,
            unit: k.unit,
            range: k.range.describe(None),
            default: (k.value)(&d).toml(),
            value: (k.value)(s).toml(),
            doc: k.doc.trim().to_string(),
            legacy: k.legacy,
        })
        .collect()
}

/// The rows as a Markdown table: key, default, unit, range, the flat key it replaces, what it
/// is.
pub fn markdown(rows: &[Row]) -> String {
    let mut out = String::from(
        "| key | default | unit | range | flat key before | what |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let cell = |s: &str| {
            if s.is_empty() {
                "–".to_string()
            } else {
                format!("`{s}`")
            }
        };
        out.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {} |\n",
            r.path(),
            cell(&r.default),
            if r.unit.is_empty() { "–" } else { r.unit },
            if r.range.is_empty() {
                "–".to_string()
            } else {
                r.range.clone()
            },
            r.legacy.map_or("–".to_string(), |l| format!("`{l}`")),
            r.doc.replace('|', "\\|"),
        ));
    }
    out
}

/// The rows as TOML: each section's table with its doc, each key with its doc, unit and range
/// on the line above it and its value (a note gives the default where the value differs); an
/// optional key without a value is written commented out.
pub fn toml(rows: &[Row]) -> String {
    let mut out = String::new();
    let mut section = "";
    for r in rows {
        if r.section != section {
            if !section.is_empty() {
                out.push('\n');
            }
            out.push_str(&format!("# {}\n[{}]\n", r.section_doc, r.section));
            section = r.section;
        }
        let mut notes: Vec<String> = Vec::new();
        if !r.unit.is_empty() && r.unit != "1" {
            notes.push(r.unit.to_string());
        }
        if !r.range.is_empty() {
            notes.push(r.range.clone());
        }
        if r.value != r.default {
            notes.push(format!(
                "default {}",
                if r.default.is_empty() {
                    "unset"
                } else {
                    &r.default
                }
            ));
        }
        let notes = if notes.is_empty() {
            String::new()
        } else {
            format!(" ({})", notes.join("; "))
        };
        out.push_str(&format!("# {}{notes}\n", r.doc));
        if r.value.is_empty() {
            out.push_str(&format!("# {} =\n", r.name));
        } else {
            out.push_str(&format!("{} = {}\n", r.name, r.value));
        }
    }
    out
}

/// Reads a key's value as the file writes it: lists of exactly the key's length (serde's
/// arrays would take the first `N` of a longer list), enumerated settings by name.
pub trait ReadValue: Sized {
    /// The value from `d`.
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error>;
}

macro_rules! read_by_serde {
    ($($t:ty),*) => {$(
        impl ReadValue for $t {
            fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                <$t as serde::Deserialize>::deserialize(d)
            }
        }
    )*};
}
read_by_serde!(f64, bool, u8, Option<f64>);

impl<const N: usize> ReadValue for [f64; N] {
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = <Vec<f64> as serde::Deserialize>::deserialize(d)?;
        let n = v.len();
        v.try_into().map_err(|_| {
            serde::de::Error::invalid_length(n, &format!("exactly {N} numbers").as_str())
        })
    }
}

impl ReadValue for [[f64; 3]; 3] {
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let rows = <Vec<Vec<f64>> as serde::Deserialize>::deserialize(d)?;
        let n = rows.len();
        let rows: Vec<[f64; 3]> = rows
            .into_iter()
            .map(|r| {
                let k = r.len();
                r.try_into()
                    .map_err(|_| serde::de::Error::invalid_length(k, &"rows of exactly 3 numbers"))
            })
            .collect::<Result<_, _>>()?;
        rows.try_into()
            .map_err(|_| serde::de::Error::invalid_length(n, &"exactly 3 rows"))
    }
}

/// The seed that reads a `T` with [`ReadValue`].
pub struct Exact<T>(std::marker::PhantomData<T>);

impl<T> Default for Exact<T> {
    fn default() -> Self {
        Exact(std::marker::PhantomData)
    }
}

impl<'de, T: ReadValue> serde::de::DeserializeSeed<'de> for Exact<T> {
    type Value = T;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<T, D::Error> {
        T::read(d)
    }
}

/// Defines a configuration section: its struct (every key optional with its default, unknown
/// keys refused, lists of exactly their length) and its key table ([`Section`]), each key once.
/// A section may hold sub-tables (`tables { … }`, each a section of its own) and fields that
/// are not keys of its table (`also { … }`); such a section implements `read_other` for the
/// names its table does not know (the flat keys of before the sub-tables).
///
/// ```ignore
/// section! {
///     /// `[estimator.latency]`: how late each report arrives behind the IMU.
///     pub struct LatencySection = "estimator.latency" {
///         /// The steering report's lag behind the IMU.
///         steering_s: f64 = 0.06, "s", Range::Within(0.0, 10.0), legacy "steering_latency_s";
///     }
/// }
/// ```
#[macro_export]
macro_rules! section {
    (
        $(#[doc = $sdoc:literal])*
        pub struct $name:ident = $path:literal {
            $(
                $(#[doc = $doc:literal])+
                $field:ident : $ty:ty = $default:expr, $unit:literal, $range:expr
                    $(, legacy $legacy:literal)? ;
            )*
        }
        $(tables {
            $($(#[doc = $tdoc:literal])+ $table:ident : $tty:ty,)*
        })?
        $(also {
            $($(#[doc = $adoc:literal])+ $also:ident : $aty:ty,)*
        })?
    ) => {
        $(#[doc = $sdoc])*
        #[derive(Debug, Clone, PartialEq, serde::Serialize)]
        pub struct $name {
            $(
                $(#[doc = $doc])+
                pub $field: $ty,
            )*
            $($(
                $(#[doc = $tdoc])+
                pub $table: $tty,
            )*)?
            $($(
                $(#[doc = $adoc])+
                #[serde(skip)]
                pub $also: $aty,
            )*)?
        }

        impl Default for $name {
            fn default() -> Self {
                $name {
                    $($field: $default,)*
                    $($($table: Default::default(),)*)?
                    $($($also: Default::default(),)*)?
                }
            }
        }

        impl $crate::config::keys::Section for $name {
            const PATH: &'static str = $path;
            const DOC: &'static str = concat!($($sdoc),*);
            const KEYS: &'static [$crate::config::keys::Key<Self>] = &[
                $(
                    $crate::config::keys::Key {
                        name: stringify!($field),
                        unit: $unit,
                        range: $range,
                        doc: concat!($($doc),+),
                        legacy: $crate::section!(@legacy $($legacy)?),
                        value: |s| $crate::config::keys::KeyValue::value(&s.$field),
                        number: |s| $crate::config::keys::KeyValue::number_mut(&mut s.$field),
                    },
                )*
            ];
        }

        impl $name {
            /// Every name the section's table takes: its keys and sub-tables.
            const NAMES: &'static [&'static str] =
                &[$(stringify!($field),)* $($(stringify!($table),)*)?];

            /// Reads `name` of the section's own table into its key or sub-table; false when it
            /// is neither.
            #[allow(unused_variables)]
            fn read_key<'de, A: serde::de::MapAccess<'de>>(
                &mut self,
                name: &str,
                map: &mut A,
            ) -> Result<bool, A::Error> {
                $(
                    if name == stringify!($field) {
                        self.$field = map.next_value_seed($crate::config::keys::Exact::default())?;
                        return Ok(true);
                    }
                )*
                $($(
                    if name == stringify!($table) {
                        self.$table = map.next_value()?;
                        return Ok(true);
                    }
                )*)?
                $crate::section!(@other self, name, map $(, $($also)*)?)
            }

            /// Checks every key of the section and its sub-tables against its range; the error
            /// names the key.
            pub fn check_all(&self) -> Result<(), $crate::config::InvalidSetting> {
                $crate::config::keys::Section::check_ranges(self)?;
                $($( self.$table.check_all()?; )*)?
                Ok(())
            }

            /// The rows of the section and its sub-tables: their values and defaults.
            pub fn all_rows(&self) -> Vec<$crate::config::keys::Row> {
                #[allow(unused_mut)]
                let mut rows = $crate::config::keys::rows(self);
                $($( rows.extend(self.$table.all_rows()); )*)?
                rows
            }

            /// The number behind the scalar number key at `path` below this section
            /// (`accel`, or `process_noise.accel` from its parent).
            pub fn number_at(&mut self, path: &str) -> Option<&mut f64> {
                $(
                    if path == stringify!($field) {
                        return $crate::config::keys::KeyValue::number_mut(&mut self.$field);
                    }
                )*
                $($(
                    if let Some(rest) = path.strip_prefix(concat!(stringify!($table), ".")) {
                        return self.$table.number_at(rest);
                    }
                )*)?
                None
            }

            /// Reads the flat `[estimator]` key `name` of before the sub-tables into its key,
            /// when it is one of this section's; false otherwise.
            #[allow(unused_variables, dead_code)]
            pub(crate) fn read_legacy<'de, A: serde::de::MapAccess<'de>>(
                &mut self,
                name: &str,
                map: &mut A,
            ) -> Result<bool, A::Error> {
                $($(
                    if name == $legacy {
                        self.$field = map.next_value_seed($crate::config::keys::Exact::default())?;
                        return Ok(true);
                    }
                )?)*
                Ok(false)
            }

            /// The key that replaces the flat key `old` (one of this section's).
            #[allow(dead_code, unused_variables)]
            pub(crate) fn new_key_of(old: &str) -> String {
                $($(
                    if old == $legacy {
                        return format!("{}.{}", $path, stringify!($field));
                    }
                )?)*
                String::new()
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct Visitor;
                impl<'de> serde::de::Visitor<'de> for Visitor {
                    type Value = $name;
                    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                        f.write_str(concat!("the table [", $path, "]"))
                    }
                    fn visit_map<A: serde::de::MapAccess<'de>>(
                        self,
                        mut map: A,
                    ) -> Result<$name, A::Error> {
                        let mut s = $name::default();
                        while let Some(name) = map.next_key::<String>()? {
                            if !s.read_key(&name, &mut map)? {
                                return Err(serde::de::Error::unknown_field(&name, $name::NAMES));
                            }
                        }
                        Ok(s)
                    }
                }
                d.deserialize_map(Visitor)
            }
        }
    };
    (@legacy) => { None };
    (@legacy $l:literal) => { Some($l) };
    (@other $s:ident, $name:ident, $map:ident) => { Ok(false) };
    (@other $s:ident, $name:ident, $map:ident, $($also:ident)*) => { $s.read_other($name, $map) };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_print_as_toml_reads_them() {
        assert_eq!(Value::Number(1.0).toml(), "1.0");
        assert_eq!(Value::Number(5e-5).toml(), "5e-5");
        assert_eq!(Value::Number(100.0).toml(), "100.0");
        assert_eq!(Value::Numbers(&[0.0, -1.5]).toml(), "[0.0, -1.5]");
        assert_eq!(Value::Name("auto").toml(), "\"auto\"");
        for v in ["1.0", "5e-5", "1e-12", "0.005235987755982988"] {
            let t: toml::Value = toml::from_str(&format!("x = {v}")).unwrap();
            assert!(t["x"].as_float().is_some(), "{v}");
        }
    }

    #[test]
    fn ranges_admit_and_describe() {
        assert!(Range::Positive.admits(1e-300, 0) && !Range::Positive.admits(0.0, 0));
        assert!(!Range::Positive.admits(f64::INFINITY, 0));
        assert!(
            Range::Between(0.0, 0.5).admits(1e-3, 0) && !Range::Between(0.0, 0.5).admits(0.5, 0)
        );
        let m = Range::NearIdentity((0.5, 1.5), (-0.5, 0.5));
        assert!(m.admits(1.2, 4) && !m.admits(1.2, 1));
        assert_eq!(Range::Within(-10.0, 10.0).describe(None), "−10 … 10");
    }
}
