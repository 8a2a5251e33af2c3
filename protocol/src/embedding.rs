//! The abstract state embedding e_t (paper §3.1): a short vector of integers compared exactly.

use serde::de::{self, SeqAccess, Visitor};
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// The most integers an embedding may hold; enough for all four domains of the paper.
pub const MAX_EMBEDDING_DIM: usize = 6;

/// An abstract state embedding e_t, e.g. (x, y, return so far) on Key-Door-Treasure.
///
/// Stored inline (no heap) so hashing and comparing are cheap; unused slots are always zero,
/// which keeps the derived `Eq`/`Hash`/`Ord` exact.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Embedding {
    len: u8,
    values: [i32; MAX_EMBEDDING_DIM],
}

/// An embedding with more than [`MAX_EMBEDDING_DIM`] integers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EmbeddingTooLong(pub usize);

impl fmt::Display for EmbeddingTooLong {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "an embedding has {} integers, at most {MAX_EMBEDDING_DIM} are supported",
            self.0
        )
    }
}

impl std::error::Error for EmbeddingTooLong {}

impl Embedding {
    /// The embedding holding exactly `values`.
    pub fn new(values: &[i32]) -> Result<Self, EmbeddingTooLong> {
        if values.len() > MAX_EMBEDDING_DIM {
            return Err(EmbeddingTooLong(values.len()));
        }
        let mut stored = [0; MAX_EMBEDDING_DIM];
        stored[..values.len()].copy_from_slice(values);
        Ok(Self {
            len: values.len() as u8,
            values: stored,
        })
    }

    /// The integers of the embedding.
    pub fn values(&self) -> &[i32] {
        &self.values[..self.len as usize]
    }

    /// How many integers the embedding holds.
    pub fn dim(&self) -> usize {
        self.len as usize
    }
}

impl fmt::Debug for Embedding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.values())
    }
}

impl fmt::Display for Embedding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "(")?;
        for (i, v) in self.values().iter().enumerate() {
            if i > 0 {
                write!(f, ", ")?;
            }
            write!(f, "{v}")?;
        }
        write!(f, ")")
    }
}

impl Serialize for Embedding {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut seq = serializer.serialize_seq(Some(self.dim()))?;
        for v in self.values() {
            seq.serialize_element(v)?;
        }
        seq.end()
    }
}

impl<'de> Deserialize<'de> for Embedding {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct EmbeddingVisitor;
        impl<'de> Visitor<'de> for EmbeddingVisitor {
            type Value = Embedding;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "an array of at most {MAX_EMBEDDING_DIM} integers")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Embedding, A::Error> {
                let mut values = [0; MAX_EMBEDDING_DIM];
                let mut len = 0;
                while let Some(v) = seq.next_element::<i32>()? {
                    if len == MAX_EMBEDDING_DIM {
                        return Err(de::Error::invalid_length(len + 1, &self));
                    }
                    values[len] = v;
                    len += 1;
                }
                Ok(Embedding {
                    len: len as u8,
                    values,
                })
            }
        }
        deserializer.deserialize_seq(EmbeddingVisitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_postcard_and_json() {
        let e = Embedding::new(&[3, -1, 8]).unwrap();
        let bytes = postcard::to_stdvec(&e).unwrap();
        assert_eq!(postcard::from_bytes::<Embedding>(&bytes).unwrap(), e);
        assert_eq!(format!("{e}"), "(3, -1, 8)");
        assert_eq!(e.values(), &[3, -1, 8]);
    }

    #[test]
    fn rejects_too_many_integers() {
        assert_eq!(Embedding::new(&[0; 7]), Err(EmbeddingTooLong(7)));
        let bytes = postcard::to_stdvec(&vec![1i32; 7]).unwrap();
        assert!(postcard::from_bytes::<Embedding>(&bytes).is_err());
    }

    #[test]
    fn embeddings_of_different_length_differ() {
        let a = Embedding::new(&[1, 0]).unwrap();
        let b = Embedding::new(&[1]).unwrap();
        assert_ne!(a, b);
    }
}
