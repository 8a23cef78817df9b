//! The one declaration of every bus struct and contract constant.
//!
//! [`bus_struct!`] takes a `#[repr(C)]` struct written as usual (doc comments, derives,
//! `#[type_name]`) plus a `#[json(...)]` note on the fields whose JSON form is not the plain
//! value, and emits from it: the struct itself (token for token, so the layout and the
//! versioned type name are exactly what is written), `zeroed()`, a [`StructLayout`] that the
//! Python mirror is generated from, and, with the `json` feature, the JSON encoding, decoding
//! and Schema (`crate::codec`) whose descriptions are the doc comments.
//!
//! JSON notes of a field:
//! - none: the value itself (integers, floats with `null` for non-finite, fixed arrays in
//!   full, nested structs as objects);
//! - `#[json(count = n)]`: an array of which only the first `n` entries are valid (`n` is
//!   another field of the struct); the JSON holds those entries only;
//! - `#[json(rows = n, stride = S)]`: a row-major block of row stride `S`, written as its
//!   rows of `n` valid entries each;
//! - `#[json(word = name, f, "description")]`: the value, followed by an informative `name`
//!   (`f(value)`, a word; left out when `f` gives `None`, ignored when decoding);
//! - `#[json(skip)]`: not in the JSON (reserved padding, 0 on the bus).
//!
//! [`contract_consts!`] declares constants and a table of them ([`Constant`]) for the same
//! generator.

/// Layout of one field of a bus struct, for the generated mirrors in other languages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldLayout {
    /// Field name.
    pub name: &'static str,
    /// The Rust type as written in the declaration (`u32`, `[f64; MAX_JOINTS]`, `Header`).
    pub rust_type: &'static str,
    /// Byte offset in the struct.
    pub offset: usize,
    /// Doc comment lines.
    pub doc: &'static [&'static str],
}

/// Layout of one bus struct, for the generated mirrors in other languages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StructLayout {
    /// Rust (and Python) name.
    pub name: &'static str,
    /// Versioned iceoryx2 type name.
    pub type_name: &'static str,
    /// Size in bytes.
    pub size: usize,
    /// Doc comment lines.
    pub doc: &'static [&'static str],
    /// Fields in memory order.
    pub fields: &'static [FieldLayout],
}

/// One contract constant, for the generated mirrors in other languages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Constant {
    /// Name.
    pub name: &'static str,
    /// Value.
    pub value: u64,
    /// Doc comment lines.
    pub doc: &'static [&'static str],
}

/// A doc comment as one line of plain text: the first paragraph, lines joined, intra-doc links
/// reduced to their text (`` [`X`](crate::X) `` reads `` `X` ``).
pub fn doc_text(lines: &[&str]) -> String {
    let mut text = String::new();
    for line in lines {
        let line = line.trim();
        if line.is_empty() {
            if text.is_empty() {
                continue;
            }
            break;
        }
        if !text.is_empty() {
            text.push(' ');
        }
        text.push_str(&plain(line));
    }
    text
}

/// One doc line without the intra-doc link syntax: `` [`X`] `` and `` [`X`](path) `` read
/// `` `X` ``.
pub fn plain(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut rest = line;
    while let Some(start) = rest.find("[`") {
        let Some(len) = rest[start..].find("`]") else {
            break;
        };
        out.push_str(&rest[..start]);
        out.push_str(&rest[start + 1..start + len + 1]);
        rest = &rest[start + len + 2..];
        if rest.starts_with('(') {
            if let Some(close) = rest.find(')') {
                rest = &rest[close + 1..];
            }
        }
    }
    out.push_str(rest);
    out
}

/// The all-zero value of a bus field type (what `zeroed()` is built from).
pub trait Zero {
    /// All bits zero.
    const ZERO: Self;
}

impl Zero for u32 {
    const ZERO: Self = 0;
}
impl Zero for u64 {
    const ZERO: Self = 0;
}
impl Zero for f64 {
    const ZERO: Self = 0.0;
}
impl<const N: usize> Zero for [f64; N] {
    const ZERO: Self = [0.0; N];
}

/// Declares constants and a table `$table` of them for the generated mirrors.
macro_rules! contract_consts {
    (
        $(#[doc = $tdoc:literal])*
        pub const $table:ident;
        $(
            $(#[doc = $doc:literal])*
            pub const $name:ident : $ty:ty = $value:expr;
        )*
    ) => {
        $(
            $(#[doc = $doc])*
            pub const $name: $ty = $value;
        )*
        $(#[doc = $tdoc])*
        pub const $table: &[$crate::declare::Constant] = &[
            $(
                $crate::declare::Constant {
                    name: stringify!($name),
                    value: $name as u64,
                    doc: &[$($doc),*],
                },
            )*
        ];
    };
}

/// Declares a bus struct (see the module documentation).
macro_rules! bus_struct {
    (
        $(#[doc = $sdoc:literal])*
        #[derive($($derive:ident),* $(,)?)]
        #[type_name($type_name:literal)]
        #[repr(C)]
        pub struct $name:ident {
            $(
                $(#[doc = $fdoc:literal])*
                $(#[json($($json:tt)*)])?
                pub $field:ident : $ty:ty,
            )*
        }
    ) => {
        $(#[doc = $sdoc])*
        #[derive($($derive),*)]
        #[type_name($type_name)]
        #[repr(C)]
        pub struct $name {
            $(
                $(#[doc = $fdoc])*
                pub $field: $ty,
            )*
        }

        impl $name {
            /// All fields zero (no joints, no parameters, every flag off).
            pub const fn zeroed() -> Self {
                $name {
                    $($field: <$ty as $crate::declare::Zero>::ZERO,)*
                }
            }

            /// The declaration, for the generated mirrors in other languages.
            pub const LAYOUT: $crate::declare::StructLayout = $crate::declare::StructLayout {
                name: stringify!($name),
                type_name: $type_name,
                size: core::mem::size_of::<$name>(),
                doc: &[$($sdoc),*],
                fields: &[
                    $(
                        $crate::declare::FieldLayout {
                            name: stringify!($field),
                            rust_type: stringify!($ty),
                            offset: core::mem::offset_of!($name, $field),
                            doc: &[$($fdoc),*],
                        },
                    )*
                ],
            };
        }

        impl $crate::declare::Zero for $name {
            const ZERO: Self = $name::zeroed();
        }

        #[cfg(feature = "json")]
        impl $crate::codec::JsonValue for $name {
            fn encode(&self, out: &mut Vec<u8>) {
                let mut first = true;
                out.push(b'{');
                $(
                    __json_encode!(self, out, first, $field, $ty, [$($($json)*)?]);
                )*
                out.push(b'}');
            }

            fn decode(
                v: &serde_json::Value,
                type_name: &'static str,
                path: &str,
            ) -> Result<Self, $crate::codec::CodecError> {
                let obj = $crate::codec::object_of(v, type_name, path)?;
                for key in obj.keys() {
                    let known = false $( || __json_knows!(key, $field, [$($($json)*)?]) )*;
                    if !known {
                        return Err($crate::codec::CodecError::Unknown {
                            type_name,
                            field: $crate::codec::join(path, key),
                        });
                    }
                }
                let mut m = $name::zeroed();
                $(
                    __json_decode!(m, obj, type_name, path, $field, $ty, [$($($json)*)?]);
                )*
                Ok(m)
            }

            fn schema(description: &str) -> serde_json::Value {
                let mut properties = serde_json::Map::new();
                let mut required: Vec<serde_json::Value> = Vec::new();
                $(
                    __json_schema!(
                        properties, required, $field, $ty, [$($fdoc),*], [$($($json)*)?]
                    );
                )*
                serde_json::json!({
                    "type": "object",
                    "description": description,
                    "properties": properties,
                    "required": required,
                    "additionalProperties": false,
                })
            }
        }
    };
}

/// JSON encoding of one field.
macro_rules! __json_encode {
    ($s:ident, $out:ident, $first:ident, $field:ident, $ty:ty, [skip]) => {};
    ($s:ident, $out:ident, $first:ident, $field:ident, $ty:ty, [count = $n:ident]) => {
        $crate::codec::key($out, &mut $first, stringify!($field));
        $crate::codec::encode_floats($out, $crate::codec::valid(&$s.$field, $s.$n));
    };
    ($s:ident, $out:ident, $first:ident, $field:ident, $ty:ty,
     [rows = $n:ident, stride = $stride:expr]) => {
        $crate::codec::key($out, &mut $first, stringify!($field));
        $crate::codec::encode_rows($out, &$s.$field, $stride, $s.$n);
    };
    ($s:ident, $out:ident, $first:ident, $field:ident, $ty:ty,
     [word = $word:ident, $f:path, $wdoc:literal]) => {
        $crate::codec::key($out, &mut $first, stringify!($field));
        $crate::codec::JsonValue::encode(&$s.$field, $out);
        if let Some(w) = $f($s.$field) {
            $crate::codec::key($out, &mut $first, stringify!($word));
            $crate::codec::encode_str($out, w);
        }
    };
    ($s:ident, $out:ident, $first:ident, $field:ident, $ty:ty, []) => {
        $crate::codec::key($out, &mut $first, stringify!($field));
        $crate::codec::JsonValue::encode(&$s.$field, $out);
    };
}

/// Whether a JSON key belongs to one field.
macro_rules! __json_knows {
    ($key:ident, $field:ident, [skip]) => {
        false
    };
    ($key:ident, $field:ident, [word = $word:ident, $f:path, $wdoc:literal]) => {
        $key == stringify!($field) || $key == stringify!($word)
    };
    ($key:ident, $field:ident, [$($json:tt)*]) => {
        $key == stringify!($field)
    };
}

/// JSON decoding of one field.
macro_rules! __json_decode {
    ($m:ident, $obj:ident, $tn:ident, $path:ident, $field:ident, $ty:ty, [skip]) => {};
    ($m:ident, $obj:ident, $tn:ident, $path:ident, $field:ident, $ty:ty,
     [count = $n:ident]) => {
        $crate::codec::decode_floats(
            $crate::codec::required($obj, $tn, $path, stringify!($field))?,
            $tn,
            stringify!($field),
            &mut $m.$field,
        )?;
    };
    ($m:ident, $obj:ident, $tn:ident, $path:ident, $field:ident, $ty:ty,
     [rows = $n:ident, stride = $stride:expr]) => {
        $crate::codec::decode_rows(
            $crate::codec::required($obj, $tn, $path, stringify!($field))?,
            $tn,
            stringify!($field),
            $stride,
            &mut $m.$field,
        )?;
    };
    ($m:ident, $obj:ident, $tn:ident, $path:ident, $field:ident, $ty:ty, [$($json:tt)*]) => {
        $m.$field = <$ty as $crate::codec::JsonValue>::decode(
            $crate::codec::required($obj, $tn, $path, stringify!($field))?,
            $tn,
            &$crate::codec::join($path, stringify!($field)),
        )?;
    };
}

/// JSON Schema of one field.
macro_rules! __json_schema {
    ($p:ident, $r:ident, $field:ident, $ty:ty, [$($doc:literal),*], [skip]) => {};
    ($p:ident, $r:ident, $field:ident, $ty:ty, [$($doc:literal),*], [count = $n:ident]) => {
        $r.push(stringify!($field).into());
        $p.insert(
            stringify!($field).into(),
            $crate::codec::floats_schema(
                &$crate::declare::doc_text(&[$($doc),*]),
                <$ty as $crate::codec::JsonValue>::MAX_ITEMS,
            ),
        );
    };
    ($p:ident, $r:ident, $field:ident, $ty:ty, [$($doc:literal),*],
     [rows = $n:ident, stride = $stride:expr]) => {
        $r.push(stringify!($field).into());
        $p.insert(
            stringify!($field).into(),
            $crate::codec::rows_schema(
                &$crate::declare::doc_text(&[$($doc),*]),
                <$ty as $crate::codec::JsonValue>::MAX_ITEMS / $stride,
                $stride,
            ),
        );
    };
    ($p:ident, $r:ident, $field:ident, $ty:ty, [$($doc:literal),*],
     [word = $word:ident, $f:path, $wdoc:literal]) => {
        __json_schema!($p, $r, $field, $ty, [$($doc),*], []);
        // Informative only, hence not required.
        $p.insert(
            stringify!($word).into(),
            serde_json::json!({"type": "string", "description": $wdoc}),
        );
    };
    ($p:ident, $r:ident, $field:ident, $ty:ty, [$($doc:literal),*], []) => {
        $r.push(stringify!($field).into());
        $p.insert(
            stringify!($field).into(),
            <$ty as $crate::codec::JsonValue>::schema(&$crate::declare::doc_text(&[$($doc),*])),
        );
    };
}
