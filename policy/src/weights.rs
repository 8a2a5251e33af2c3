//! Byte formats for weights (learner → actors) and checkpoints (learner → disk).
//!
//! Both are little-endian and end in a 64-bit FNV-1a checksum of everything before it, so a
//! torn or flipped file is reported rather than loaded. Shapes are checked against the
//! configuration before any tensor is read, so a corrupt length never drives an allocation.
//!
//! Weights: magic `DTSILPOL`, version u32, configuration (feature_dim, head kind, head size,
//! demo_len, embed, hidden, then the observation's channels, height and width, all 0 for a
//! policy without one: nine u32), tensor list, checksum u64. Version 1 had no observation
//! fields (six u32); it is still read, as a policy without observation.
//!
//! Checkpoint: magic `DTSILCKP`, version u32, hyper-parameters (lr f64; clip, value_coef,
//! entropy_coef, max_grad_norm f32), Adam step count u64, length u64 + a complete weights
//! blob, tensor list of Adam's first moments, tensor list of its second moments, checksum u64.
//!
//! A tensor list is a count u32 and, per parameter in storage order (see `network::specs`),
//! rows u32, columns u32 and rows × columns f32 in row-major order.

use crate::{Head, Observation, PolicyConfig, PolicyError, network};

/// Version of the weights and checkpoint formats; bump it whenever the layout or the meaning
/// of a stored tensor changes.
pub const WEIGHTS_FORMAT_VERSION: u32 = 2;

/// The oldest version still read: version 1 is version 2 without the observation fields.
const OLDEST_READ_VERSION: u32 = 1;

/// First bytes of a weights blob.
pub const WEIGHTS_MAGIC: [u8; 8] = *b"DTSILPOL";

/// First bytes of a trainer checkpoint.
pub const CHECKPOINT_MAGIC: [u8; 8] = *b"DTSILCKP";

/// 64-bit FNV-1a: no dependency, and enough to catch accidental corruption.
pub(crate) fn fnv1a(bytes: &[u8]) -> u64 {
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    for &b in bytes {
        hash ^= u64::from(b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    hash
}

/// Appends the little-endian fields of a format.
#[derive(Default)]
pub(crate) struct Writer {
    pub bytes: Vec<u8>,
}

impl Writer {
    pub fn with_header(magic: [u8; 8], capacity: usize) -> Writer {
        let mut w = Writer {
            bytes: Vec::with_capacity(capacity + 64),
        };
        w.bytes.extend_from_slice(&magic);
        w.u32(WEIGHTS_FORMAT_VERSION);
        w
    }
    pub fn u32(&mut self, v: u32) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u64(&mut self, v: u64) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f32(&mut self, v: f32) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    pub fn config(&mut self, c: &PolicyConfig) {
        self.u32(c.feature_dim as u32);
        self.u32(c.head.tag());
        self.u32(c.head.policy_outputs() as u32);
        self.u32(c.demo_len as u32);
        self.u32(c.embed as u32);
        self.u32(c.hidden as u32);
        let o = c
            .observation
            .map_or([0; 3], |o| [o.channels, o.height, o.width]);
        for side in o {
            self.u32(side as u32);
        }
    }
    /// A list of tensors: count, then for each its rows, columns and values.
    pub fn tensors(&mut self, shapes: &[[usize; 2]], values: &[Vec<f32>]) {
        self.u32(values.len() as u32);
        for (shape, v) in shapes.iter().zip(values) {
            self.u32(shape[0] as u32);
            self.u32(shape[1] as u32);
            for x in v {
                self.f32(*x);
            }
        }
    }
    pub fn finish(mut self) -> Vec<u8> {
        let sum = fnv1a(&self.bytes);
        self.u64(sum);
        self.bytes
    }
}

/// Reads the fields back, turning every shortfall into [`PolicyError::Truncated`].
pub(crate) struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    version: u32,
}

impl<'a> Reader<'a> {
    /// Checks magic and version and positions after them.
    pub fn open(bytes: &'a [u8], magic: [u8; 8], kind: &'static str) -> Result<Self, PolicyError> {
        let mut r = Reader {
            bytes,
            pos: 0,
            version: WEIGHTS_FORMAT_VERSION,
        };
        let found = r
            .take(8, "magic")
            .map_err(|_| PolicyError::BadMagic { expected: kind })?;
        if found != magic {
            return Err(PolicyError::BadMagic { expected: kind });
        }
        let version = r.u32("format version")?;
        r.version = version;
        if !(OLDEST_READ_VERSION..=WEIGHTS_FORMAT_VERSION).contains(&version) {
            return Err(PolicyError::UnsupportedVersion {
                found: version,
                supported: WEIGHTS_FORMAT_VERSION,
            });
        }
        Ok(r)
    }
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], PolicyError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len());
        let end = end.ok_or(PolicyError::Truncated { what })?;
        let s = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], PolicyError> {
        Ok(self.take(N, what)?.try_into().expect("length taken"))
    }
    pub fn u32(&mut self, what: &'static str) -> Result<u32, PolicyError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }
    pub fn u64(&mut self, what: &'static str) -> Result<u64, PolicyError> {
        Ok(u64::from_le_bytes(self.array(what)?))
    }
    pub fn f32(&mut self, what: &'static str) -> Result<f32, PolicyError> {
        Ok(f32::from_le_bytes(self.array(what)?))
    }
    pub fn f64(&mut self, what: &'static str) -> Result<f64, PolicyError> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }
    pub fn bytes(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], PolicyError> {
        self.take(n, what)
    }
    pub fn config(&mut self) -> Result<PolicyConfig, PolicyError> {
        let feature_dim = self.u32("config")? as usize;
        let tag = self.u32("config")?;
        let size = self.u32("config")? as usize;
        let head = Head::from_tag(tag, size)
            .ok_or_else(|| PolicyError::InvalidConfig(format!("unknown head kind {tag}")))?;
        let mut config = PolicyConfig {
            feature_dim,
            head,
            demo_len: self.u32("config")? as usize,
            embed: self.u32("config")? as usize,
            hidden: self.u32("config")? as usize,
            observation: None,
        };
        if self.version >= 2 {
            let [channels, height, width] = [
                self.u32("config")? as usize,
                self.u32("config")? as usize,
                self.u32("config")? as usize,
            ];
            if [channels, height, width] != [0; 3] {
                config.observation = Some(Observation {
                    channels,
                    height,
                    width,
                });
            }
        }
        config.validate()?;
        Ok(config)
    }
    /// Reads a tensor list that must have exactly the shapes of `config`'s parameters.
    pub fn tensors(
        &mut self,
        config: &PolicyConfig,
        what: &'static str,
    ) -> Result<Vec<Vec<f32>>, PolicyError> {
        let shapes = network::shapes(config);
        let names = network::names(config);
        let count = self.u32(what)? as usize;
        if count != shapes.len() {
            return Err(PolicyError::Corrupt(format!(
                "{what}: {count} tensors stored, the network has {}",
                shapes.len()
            )));
        }
        let mut out = Vec::with_capacity(count);
        for (shape, name) in shapes.iter().zip(names) {
            let stored = [self.u32(what)? as usize, self.u32(what)? as usize];
            if stored != *shape {
                return Err(PolicyError::Corrupt(format!(
                    "{what}: tensor {name} stored as {stored:?}, the network has {shape:?}"
                )));
            }
            let raw = self.take(4 * shape[0] * shape[1], what)?;
            out.push(
                raw.chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().expect("chunk of 4")))
                    .collect(),
            );
        }
        Ok(out)
    }
    /// Checks that only the checksum is left and that it matches.
    pub fn finish(mut self) -> Result<(), PolicyError> {
        let body = self.pos;
        let stored = self.u64("checksum")?;
        if self.pos != self.bytes.len() {
            return Err(PolicyError::Corrupt(format!(
                "{} unexpected bytes after the checksum",
                self.bytes.len() - self.pos
            )));
        }
        if fnv1a(&self.bytes[..body]) != stored {
            return Err(PolicyError::ChecksumMismatch);
        }
        Ok(())
    }
}

/// Encodes weights: magic, version, configuration, parameter tensors, checksum.
pub(crate) fn encode_weights(config: &PolicyConfig, values: &[Vec<f32>]) -> Vec<u8> {
    let floats: usize = values.iter().map(Vec::len).sum();
    let mut w = Writer::with_header(WEIGHTS_MAGIC, 4 * floats + 8 * values.len());
    w.config(config);
    w.tensors(&network::shapes(config), values);
    w.finish()
}

/// Decodes weights written by [`encode_weights`].
pub fn decode_weights(bytes: &[u8]) -> Result<(PolicyConfig, Vec<Vec<f32>>), PolicyError> {
    let mut r = Reader::open(bytes, WEIGHTS_MAGIC, "weights")?;
    let config = r.config()?;
    let values = r.tensors(&config, "weights")?;
    r.finish()?;
    Ok((config, values))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `bytes` (version 2, no observation) rewritten as version 1 wrote them.
    fn as_version_1(bytes: &[u8]) -> Vec<u8> {
        // magic 8, version 4, six config fields 24, then the three observation fields.
        let mut v1 = bytes[..8].to_vec();
        v1.extend_from_slice(&1u32.to_le_bytes());
        v1.extend_from_slice(&bytes[12..36]);
        assert_eq!(&bytes[36..48], &[0u8; 12], "no observation");
        v1.extend_from_slice(&bytes[48..bytes.len() - 8]);
        let sum = fnv1a(&v1);
        v1.extend_from_slice(&sum.to_le_bytes());
        v1
    }

    #[test]
    fn version_1_weights_still_load_as_a_policy_without_observation() {
        let c = PolicyConfig::categorical(3, 5);
        let values = network::init_values(&c, 4);
        let v2 = encode_weights(&c, &values);
        let (config, read) = decode_weights(&as_version_1(&v2)).expect("version 1 reads");
        assert_eq!(config, c);
        assert_eq!(read, values);
    }

    #[test]
    fn an_observation_too_small_for_the_torso_is_refused() {
        let c = PolicyConfig::categorical(3, 5).with_observation(Observation::ATARI);
        let mut bytes = encode_weights(&c, &network::init_values(&c, 1));
        // Height 84 → 20, below the torso's 36.
        bytes[40..44].copy_from_slice(&20u32.to_le_bytes());
        let body = bytes.len() - 8;
        let sum = fnv1a(&bytes[..body]);
        bytes[body..].copy_from_slice(&sum.to_le_bytes());
        let e = decode_weights(&bytes).unwrap_err().to_string();
        assert!(e.contains("20 × 84") && e.contains("36 × 36"), "{e}");
    }
}
