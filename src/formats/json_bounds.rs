//! Reading untrusted JSON within bounds.
//!
//! Parsing a file into `serde_json::Value` costs memory out of all proportion to its size:
//! every `0,` (2 bytes) becomes a 32-byte value, every `[],` a 32-byte value and a vector, so a
//! 64 MB file of them takes over a gigabyte before anything can say it is not a model. Here:
//!
//! - [`check_syntax`]: the whole text is valid JSON, checked without building anything;
//! - [`Head`]: the top-level object's scalar fields, read without building the rest (a field
//!   that is not a scalar is skipped, not kept);
//! - [`parse_cost`]: what a typed parse of the text would allocate at most, estimated in one
//!   pass over the bytes, so a text whose structure would cost more than a budget is refused
//!   before it is parsed.

use serde::de::{Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use std::collections::HashMap;

/// The text is JSON (syntax only; nothing is built). The error is serde_json's.
pub fn check_syntax(text: &str) -> Result<(), serde_json::Error> {
    serde_json::from_str::<IgnoredAny>(text).map(|_| ())
}

/// A top-level field's value, if it is a string or a non-negative integer.
#[derive(Debug, Clone, PartialEq)]
pub enum Scalar {
    Str(String),
    U64(u64),
    /// Another type (a number that is not a u64, a bool, null, an array, an object): skipped.
    Other,
}

impl<'de> serde::Deserialize<'de> for Scalar {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Scalar;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("any JSON value")
            }
            fn visit_str<E>(self, v: &str) -> Result<Scalar, E> {
                // Strings past this are no field this crate reads; not kept.
                Ok(if v.len() <= 4096 {
                    Scalar::Str(v.to_string())
                } else {
                    Scalar::Other
                })
            }
            fn visit_u64<E>(self, v: u64) -> Result<Scalar, E> {
                Ok(Scalar::U64(v))
            }
            fn visit_i64<E>(self, _: i64) -> Result<Scalar, E> {
                Ok(Scalar::Other)
            }
            fn visit_f64<E>(self, _: f64) -> Result<Scalar, E> {
                Ok(Scalar::Other)
            }
            fn visit_bool<E>(self, _: bool) -> Result<Scalar, E> {
                Ok(Scalar::Other)
            }
            fn visit_unit<E>(self) -> Result<Scalar, E> {
                Ok(Scalar::Other)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Scalar, A::Error> {
                while a.next_element::<IgnoredAny>()?.is_some() {}
                Ok(Scalar::Other)
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Scalar, A::Error> {
                while a.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
                Ok(Scalar::Other)
            }
        }
        d.deserialize_any(V)
    }
}

/// The named fields of the top-level object: scalars kept, everything else only noted as
/// present; other fields skipped.
#[derive(Debug, Default)]
pub struct Head {
    pub fields: HashMap<String, Scalar>,
}

impl Head {
    /// The fields `keys` of `text`'s top-level object; `None` when the text is not an object.
    pub fn read(text: &str, keys: &[&str]) -> Result<Option<Head>, serde_json::Error> {
        if !text.trim_start().starts_with('{') {
            return Ok(None);
        }
        struct V<'k>(&'k [&'k str]);
        impl<'de> Visitor<'de> for V<'_> {
            type Value = Head;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Head, A::Error> {
                let mut h = Head::default();
                while let Some(k) = a.next_key::<std::borrow::Cow<'de, str>>()? {
                    if self.0.contains(&k.as_ref()) {
                        let v = a.next_value::<Scalar>()?;
                        h.fields.insert(k.into_owned(), v);
                    } else {
                        a.next_value::<IgnoredAny>()?;
                    }
                }
                Ok(h)
            }
        }
        let mut de = serde_json::Deserializer::from_str(text);
        let h = de.deserialize_map(V(keys))?;
        de.end()?;
        Ok(Some(h))
    }

    /// The string field `key` (`None`: missing or not a string).
    pub fn str(&self, key: &str) -> Option<&str> {
        match self.fields.get(key) {
            Some(Scalar::Str(s)) => Some(s),
            _ => None,
        }
    }

    /// The non-negative integer field `key`.
    pub fn u64(&self, key: &str) -> Option<u64> {
        match self.fields.get(key) {
            Some(Scalar::U64(v)) => Some(*v),
            _ => None,
        }
    }

    pub fn has(&self, key: &str) -> bool {
        self.fields.contains_key(key)
    }
}

/// Bytes a typed parse of `text` may allocate, from above: each array, object and string may
/// become a vector or a string (a 24-byte header and its allocation's overhead: 32 bytes),
/// each number an 8-byte element. One pass over the bytes, nothing allocated.
pub fn parse_cost(text: &str) -> u64 {
    let (mut containers, mut strings, mut numbers) = (0u64, 0u64, 0u64);
    let (mut in_string, mut escaped, mut in_number) = (false, false, false);
    for &b in text.as_bytes() {
        if in_string {
            if escaped {
                escaped = false;
            } else if b == b'\\' {
                escaped = true;
            } else if b == b'"' {
                in_string = false;
            }
            continue;
        }
        let digit = b.is_ascii_digit() || b == b'-';
        if digit && !in_number {
            numbers += 1;
        }
        in_number = digit || (in_number && matches!(b, b'.' | b'e' | b'E' | b'+'));
        match b {
            b'"' => {
                in_string = true;
                strings += 1;
            }
            b'[' | b'{' => containers += 1,
            _ => {}
        }
    }
    32 * (containers + strings) + 8 * numbers
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_keeps_scalars_and_skips_the_rest() {
        let keys = ["format", "version", "model", "n"];
        let text = r#"{"format":"x","version":3,"model":{"a":[1,2,[]]},"n":-1,"other":"y"}"#;
        let h = Head::read(text, &keys).unwrap().unwrap();
        assert_eq!(h.str("format"), Some("x"));
        assert_eq!(h.u64("version"), Some(3));
        assert!(h.has("model") && h.str("model").is_none());
        assert_eq!(h.fields.get("n"), Some(&Scalar::Other));
        assert!(!h.has("other"));
        assert!(Head::read("[0,0,0]", &keys).unwrap().is_none());
        assert!(Head::read(r#"{"a":1} x"#, &keys).is_err());
    }

    #[test]
    fn cost_counts_what_a_parse_would_build() {
        assert_eq!(parse_cost("[0,0,0]"), 32 + 3 * 8);
        assert_eq!(parse_cost(r#"["a,[","b"]"#), 32 + 2 * 32);
        assert_eq!(parse_cost("[[],[],{}]"), 4 * 32);
        assert_eq!(parse_cost("[-1.5e-3, 12]"), 32 + 2 * 8);
        assert_eq!(parse_cost(r#"["\"[", 1]"#), 32 + 32 + 8);
    }
}
