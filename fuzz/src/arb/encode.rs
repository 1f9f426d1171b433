//! The inverse of the decoder: the bytes that decode to a given value (for writing seeds).

use super::{ArbError, FLOATS, INTS, STRINGS};
use serde::ser::{self, Serialize};

pub(super) struct Encoder(pub(super) Vec<u8>);

impl Encoder {
    fn int(&mut self, v: u64) {
        if v < 200 {
            self.0.push(v as u8);
        } else if let Some(i) = INTS.iter().position(|&x| x == v) {
            self.0.push(200 + i as u8);
        } else {
            self.0.push(255);
            self.0.extend_from_slice(&v.to_le_bytes());
        }
    }

    fn float(&mut self, v: f64) {
        if let Some(i) = FLOATS.iter().position(|x| x.to_bits() == v.to_bits()) {
            self.0.push(i as u8 + 1);
            return;
        }
        let m = v * 16.0 + 128.0;
        if m.fract() == 0.0 && m > FLOATS.len() as f64 && m <= 255.0 {
            self.0.push(m as u8);
        } else {
            self.0.push(0);
            self.0.extend_from_slice(&v.to_le_bytes());
        }
    }

    fn len(&mut self, n: usize) {
        if n < 128 {
            self.0.push(n as u8);
        } else {
            self.0.push(255);
            self.0.extend_from_slice(&(n as u32).to_le_bytes());
        }
    }

    fn string(&mut self, s: &str) {
        let d = STRINGS.len();
        if let Some(i) = STRINGS.iter().position(|&x| x == s) {
            self.0.push(i as u8 + 1);
        } else if s.len() < 255 - d - 1 {
            self.0.push((s.len() + d + 1) as u8);
            self.0.extend_from_slice(s.as_bytes());
        } else {
            let n = s.len().min(u16::MAX as usize);
            self.0.push(0);
            self.0.extend_from_slice(&(n as u16).to_le_bytes());
            self.0.extend_from_slice(&s.as_bytes()[..n]);
        }
    }
}

macro_rules! ser_int {
    ($($m:ident $t:ty),*) => {$(
        #[allow(trivial_numeric_casts)]
        fn $m(self, v: $t) -> Result<(), ArbError> {
            self.int(v as u64);
            Ok(())
        }
    )*};
}

impl ser::Serializer for &mut Encoder {
    type Ok = ();
    type Error = ArbError;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeTupleVariant = Self;
    type SerializeMap = Self;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    ser_int!(serialize_u8 u8, serialize_u16 u16, serialize_u32 u32, serialize_u64 u64,
        serialize_i8 i8, serialize_i16 i16, serialize_i32 i32, serialize_i64 i64);

    fn serialize_bool(self, v: bool) -> Result<(), ArbError> {
        self.0.push(v as u8);
        Ok(())
    }
    fn serialize_f32(self, v: f32) -> Result<(), ArbError> {
        self.float(v as f64);
        Ok(())
    }
    fn serialize_f64(self, v: f64) -> Result<(), ArbError> {
        self.float(v);
        Ok(())
    }
    fn serialize_char(self, v: char) -> Result<(), ArbError> {
        self.int(v as u64);
        Ok(())
    }
    fn serialize_str(self, v: &str) -> Result<(), ArbError> {
        self.string(v);
        Ok(())
    }
    fn serialize_bytes(self, v: &[u8]) -> Result<(), ArbError> {
        self.len(v.len());
        self.0.extend_from_slice(v);
        Ok(())
    }
    fn serialize_none(self) -> Result<(), ArbError> {
        self.0.push(0);
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<(), ArbError> {
        self.0.push(1);
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), ArbError> {
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), ArbError> {
        Ok(())
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        i: u32,
        _: &'static str,
    ) -> Result<(), ArbError> {
        self.0.push(i as u8);
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), ArbError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        i: u32,
        _: &'static str,
        v: &T,
    ) -> Result<(), ArbError> {
        self.0.push(i as u8);
        v.serialize(self)
    }
    fn serialize_seq(self, n: Option<usize>) -> Result<Self, ArbError> {
        let n = n.ok_or_else(|| ArbError("sequences need a known length".into()))?;
        self.len(n);
        Ok(self)
    }
    fn serialize_tuple(self, _: usize) -> Result<Self, ArbError> {
        Ok(self)
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Self, ArbError> {
        Ok(self)
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        i: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, ArbError> {
        self.0.push(i as u8);
        Ok(self)
    }
    fn serialize_map(self, n: Option<usize>) -> Result<Self, ArbError> {
        self.serialize_seq(n)
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, ArbError> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        i: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, ArbError> {
        self.0.push(i as u8);
        Ok(self)
    }
}

macro_rules! compound {
    ($($tr:ident $m:ident),*) => {$(
        impl ser::$tr for &mut Encoder {
            type Ok = ();
            type Error = ArbError;
            fn $m<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), ArbError> {
                v.serialize(&mut **self)
            }
            fn end(self) -> Result<(), ArbError> {
                Ok(())
            }
        }
    )*};
}

compound!(SerializeSeq serialize_element, SerializeTuple serialize_element,
    SerializeTupleStruct serialize_field, SerializeTupleVariant serialize_field);

impl ser::SerializeMap for &mut Encoder {
    type Ok = ();
    type Error = ArbError;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, k: &T) -> Result<(), ArbError> {
        k.serialize(&mut **self)
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), ArbError> {
        v.serialize(&mut **self)
    }
    fn end(self) -> Result<(), ArbError> {
        Ok(())
    }
}

impl ser::SerializeStruct for &mut Encoder {
    type Ok = ();
    type Error = ArbError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        _: &'static str,
        v: &T,
    ) -> Result<(), ArbError> {
        v.serialize(&mut **self)
    }
    fn end(self) -> Result<(), ArbError> {
        Ok(())
    }
}

impl ser::SerializeStructVariant for &mut Encoder {
    type Ok = ();
    type Error = ArbError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        _: &'static str,
        v: &T,
    ) -> Result<(), ArbError> {
        v.serialize(&mut **self)
    }
    fn end(self) -> Result<(), ArbError> {
        Ok(())
    }
}
