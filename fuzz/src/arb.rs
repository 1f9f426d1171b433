//! Arbitrary values of any `serde` type from fuzz bytes ([`from_bytes`]), and the inverse
//! ([`to_bytes`], to write seeds). Every byte string decodes: a message is built field by field,
//! and a field past the end of the input is zero, empty or false.
//!
//! Per value: integers are one byte below 200, a boundary value (200..=254) or 8 raw bytes (255);
//! floats a boundary value (1..), a sixteenth in [-8, 8) (past the table) or 8 raw bytes (0);
//! strings a name from [`STRINGS`], a short raw string or a long one; sequence lengths one byte
//! below 128, a boundary length (up to 200 000: past every node limit) or a raw `u32` (clamped).

use serde::de::{self, DeserializeSeed, IntoDeserializer, Visitor};
use serde::ser::{self, Serialize};

mod encode;
use encode::Encoder;

/// Names the nodes know and names they must refuse (paths, empties, long ones).
pub const STRINGS: &[&str] = &[
    "",
    "toy",
    "g1",
    "h1",
    "left",
    "right",
    "pelvis",
    "toy/pelvis",
    "world",
    "cholecystectomy",
    "inguinal_hernia",
    "sleeve_gastrectomy",
    "endoscope",
    "wristed",
    "every-port",
    "exact",
    "base-mount",
    "base",
    "heuristic",
    "toy_0",
    "toy_1",
    "loading",
    "broken",
    "../config/tools/endoscope",
    "/dev/zero",
    "a/b",
    "..",
    " ",
    "\0",
    "é\u{202e}",
    "LEFT",
];

const INTS: &[u64] = &[
    0,
    1,
    2,
    12,
    13,
    255,
    256,
    360,
    361,
    4096,
    5000,
    5001,
    20_000,
    20_001,
    65_535,
    1 << 20,
    i32::MAX as u64,
    1 << 31,
    u32::MAX as u64,
    1 << 32,
    i64::MAX as u64,
    1 << 63,
    u64::MAX,
];

const FLOATS: &[f64] = &[
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    0.8,
    1e-9,
    1e-300,
    f64::MIN_POSITIVE,
    1e9,
    1e300,
    -1e300,
    f64::MAX,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NAN,
    std::f64::consts::FRAC_1_SQRT_2,
];

const LENGTHS: &[usize] = &[
    128, 255, 256, 1000, 4096, 5000, 5001, 20_000, 20_001, 100_000, 200_000,
];
/// Longest sequence decoded from a raw length.
pub const MAX_LEN: usize = 200_000;
const LONG: usize = 10_000;

/// Why a value could not be decoded or encoded (a type this format does not carry).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct ArbError(String);

impl de::Error for ArbError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        ArbError(msg.to_string())
    }
}

impl ser::Error for ArbError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        ArbError(msg.to_string())
    }
}

/// A value of `T` from `data`.
pub fn from_bytes<T: de::DeserializeOwned>(data: &[u8]) -> Result<T, ArbError> {
    T::deserialize(&mut Decoder { data, at: 0 })
}

/// The bytes [`from_bytes`] decodes to `v` (floats, lengths and strings exactly).
pub fn to_bytes<T: Serialize>(v: &T) -> Result<Vec<u8>, ArbError> {
    let mut e = Encoder(Vec::new());
    v.serialize(&mut e)?;
    Ok(e.0)
}

struct Decoder<'a> {
    data: &'a [u8],
    at: usize,
}

impl Decoder<'_> {
    fn byte(&mut self) -> u8 {
        let b = self.data.get(self.at).copied().unwrap_or(0);
        self.at += 1;
        b
    }

    fn raw8(&mut self) -> [u8; 8] {
        std::array::from_fn(|_| self.byte())
    }

    fn int(&mut self) -> u64 {
        match self.byte() {
            m @ 0..200 => m as u64,
            m @ 200..=254 => INTS[(m - 200) as usize % INTS.len()],
            _ => u64::from_le_bytes(self.raw8()),
        }
    }

    fn float(&mut self) -> f64 {
        match self.byte() {
            0 => f64::from_le_bytes(self.raw8()),
            m if (m as usize) <= FLOATS.len() => FLOATS[m as usize - 1],
            m => (m as f64 - 128.0) / 16.0,
        }
    }

    fn len(&mut self) -> usize {
        match self.byte() {
            m @ 0..128 => m as usize,
            m @ 128..=250 => LENGTHS[(m - 128) as usize % LENGTHS.len()],
            _ => (u32::from_le_bytes(std::array::from_fn(|_| self.byte())) as usize).min(MAX_LEN),
        }
    }

    fn string(&mut self) -> String {
        let d = STRINGS.len() as u8;
        match self.byte() {
            0 => {
                let n = u16::from_le_bytes([self.byte(), self.byte()]) as usize;
                self.raw_string(n)
            }
            m if m <= d => STRINGS[m as usize - 1].to_string(),
            255 => "x".repeat(LONG),
            m => self.raw_string((m - d - 1) as usize),
        }
    }

    fn raw_string(&mut self, n: usize) -> String {
        let end = (self.at + n).min(self.data.len());
        let s = String::from_utf8_lossy(self.data.get(self.at..end).unwrap_or(&[])).into_owned();
        self.at += n;
        s
    }
}

macro_rules! de_int {
    ($($m:ident $v:ident $t:ty),*) => {$(
        #[allow(trivial_numeric_casts)]
        fn $m<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
            v.$v(self.int() as $t)
        }
    )*};
}

impl<'de> de::Deserializer<'de> for &mut Decoder<'_> {
    type Error = ArbError;

    de_int!(deserialize_u8 visit_u8 u8, deserialize_u16 visit_u16 u16, deserialize_u32 visit_u32 u32,
        deserialize_u64 visit_u64 u64, deserialize_i8 visit_i8 i8, deserialize_i16 visit_i16 i16,
        deserialize_i32 visit_i32 i32, deserialize_i64 visit_i64 i64);

    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, ArbError> {
        Err(ArbError("self-describing values are not supported".into()))
    }
    fn deserialize_bool<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        v.visit_bool(self.byte() & 1 == 1)
    }
    fn deserialize_f32<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        v.visit_f32(self.float() as f32)
    }
    fn deserialize_f64<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        v.visit_f64(self.float())
    }
    fn deserialize_char<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        v.visit_char(char::from_u32(self.int() as u32).unwrap_or('?'))
    }
    fn deserialize_str<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        v.visit_string(self.string())
    }
    fn deserialize_string<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        v.visit_string(self.string())
    }
    fn deserialize_bytes<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        let n = self.len();
        v.visit_byte_buf((0..n).map(|_| self.byte()).collect())
    }
    fn deserialize_byte_buf<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        self.deserialize_bytes(v)
    }
    fn deserialize_option<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        if self.byte() & 1 == 1 {
            v.visit_some(self)
        } else {
            v.visit_none()
        }
    }
    fn deserialize_unit<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        v.visit_unit()
    }
    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        v: V,
    ) -> Result<V::Value, ArbError> {
        v.visit_unit()
    }
    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        v: V,
    ) -> Result<V::Value, ArbError> {
        v.visit_newtype_struct(self)
    }
    fn deserialize_seq<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        let n = self.len();
        v.visit_seq(Items { d: self, left: n })
    }
    fn deserialize_tuple<V: Visitor<'de>>(self, n: usize, v: V) -> Result<V::Value, ArbError> {
        v.visit_seq(Items { d: self, left: n })
    }
    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        n: usize,
        v: V,
    ) -> Result<V::Value, ArbError> {
        v.visit_seq(Items { d: self, left: n })
    }
    fn deserialize_map<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        let n = self.len();
        v.visit_map(Items { d: self, left: n })
    }
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, ArbError> {
        v.visit_seq(Items {
            d: self,
            left: fields.len(),
        })
    }
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _: &'static str,
        variants: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, ArbError> {
        let i = self.byte() as usize % variants.len().max(1);
        v.visit_enum(Variant {
            d: self,
            i: i as u32,
        })
    }
    fn deserialize_identifier<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ArbError> {
        v.visit_u32(self.byte() as u32)
    }
    fn deserialize_ignored_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, ArbError> {
        Err(ArbError("ignored values are not supported".into()))
    }
}

struct Items<'a, 'b> {
    d: &'a mut Decoder<'b>,
    left: usize,
}

impl<'de> de::SeqAccess<'de> for Items<'_, '_> {
    type Error = ArbError;
    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, ArbError> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        seed.deserialize(&mut *self.d).map(Some)
    }
    fn size_hint(&self) -> Option<usize> {
        Some(self.left.min(4096))
    }
}

impl<'de> de::MapAccess<'de> for Items<'_, '_> {
    type Error = ArbError;
    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, ArbError> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        seed.deserialize(&mut *self.d).map(Some)
    }
    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, ArbError> {
        seed.deserialize(&mut *self.d)
    }
}

struct Variant<'a, 'b> {
    d: &'a mut Decoder<'b>,
    i: u32,
}

impl<'a, 'b, 'de> de::EnumAccess<'de> for Variant<'a, 'b> {
    type Error = ArbError;
    type Variant = &'a mut Decoder<'b>;
    fn variant_seed<V: DeserializeSeed<'de>>(
        self,
        seed: V,
    ) -> Result<(V::Value, Self::Variant), ArbError> {
        let v = seed.deserialize(self.i.into_deserializer())?;
        Ok((v, self.d))
    }
}

impl<'de> de::VariantAccess<'de> for &mut Decoder<'_> {
    type Error = ArbError;
    fn unit_variant(self) -> Result<(), ArbError> {
        Ok(())
    }
    fn newtype_variant_seed<T: DeserializeSeed<'de>>(self, seed: T) -> Result<T::Value, ArbError> {
        seed.deserialize(self)
    }
    fn tuple_variant<V: Visitor<'de>>(self, n: usize, v: V) -> Result<V::Value, ArbError> {
        de::Deserializer::deserialize_tuple(self, n, v)
    }
    fn struct_variant<V: Visitor<'de>>(
        self,
        fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, ArbError> {
        de::Deserializer::deserialize_tuple(self, fields.len(), v)
    }
}
