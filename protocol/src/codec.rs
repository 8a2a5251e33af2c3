//! The envelope of every message: a magic tag and the protocol version, then postcard.

use crate::episode::Rejection;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Bumped on every change to a message type; checked on every message received.
pub const PROTOCOL_VERSION: u16 = 10;

const MAGIC: [u8; 2] = *b"DT";
const HEADER_LEN: usize = 4;

/// Encodes `message` behind the envelope into `out` (cleared first).
pub fn encode_into<T: Serialize>(message: &T, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&PROTOCOL_VERSION.to_le_bytes());
    // Serialising plain data into a Vec cannot fail.
    let body = postcard::to_extend(message, std::mem::take(out)).expect("postcard into a Vec");
    *out = body;
}

/// Encodes `message` behind the envelope.
pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    let mut out = Vec::new();
    encode_into(message, &mut out);
    out
}

/// Decodes a message, checking the envelope and that no byte is left over.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, Rejection> {
    if bytes.len() < HEADER_LEN || bytes[..2] != MAGIC {
        return Err(Rejection::Undecodable);
    }
    if u16::from_le_bytes([bytes[2], bytes[3]]) != PROTOCOL_VERSION {
        return Err(Rejection::WrongVersion);
    }
    match postcard::take_from_bytes::<T>(&bytes[HEADER_LEN..]) {
        Ok((message, [])) => Ok(message),
        _ => Err(Rejection::Undecodable),
    }
}

/// The postcard body behind the envelope of a message that [`decode`] accepted.
pub fn body(bytes: &[u8]) -> &[u8] {
    &bytes[HEADER_LEN..]
}

/// An envelope of another protocol version, for tests of version checking.
pub fn encode_with_version<T: Serialize>(message: &T, version: u16) -> Vec<u8> {
    let mut out = encode(message);
    out[2..4].copy_from_slice(&version.to_le_bytes());
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::BufferRequest;

    #[test]
    fn round_trip_and_rejections() {
        let request = BufferRequest::Top { n: 7 };
        let bytes = encode(&request);
        assert_eq!(decode::<BufferRequest>(&bytes), Ok(request.clone()));
        assert_eq!(
            decode::<BufferRequest>(&encode_with_version(&request, 99)),
            Err(Rejection::WrongVersion)
        );
        assert_eq!(
            decode::<BufferRequest>(b"garbage"),
            Err(Rejection::Undecodable)
        );
        let mut trailing = bytes.clone();
        trailing.push(0);
        assert_eq!(
            decode::<BufferRequest>(&trailing),
            Err(Rejection::Undecodable)
        );
        assert_eq!(
            decode::<BufferRequest>(&bytes[..bytes.len() - 1]),
            Err(Rejection::Undecodable)
        );
    }
}
