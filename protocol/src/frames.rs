//! A pixel env's observations o_t in a rollout segment, each frame carried once.
//!
//! Consecutive stacks share all but one frame, so a step whose stack is the previous step's
//! shifted by one frame carries only its newest frame; any other step (the segment's first,
//! an episode's first, a step after steps the segment leaves out) carries its whole stack.
//! Then the frames carried so far always end in the latest step's stack: every step's stack
//! is one contiguous slice of the bytes, read in place.

use serde::{Deserialize, Serialize};

/// The largest frame a sequence from the wire may declare (Atari's are 84 × 84 = 7,056
/// bytes; 256 × 256 grey fits): a size beyond it is refused before anything is allocated
/// for it, so one stack unpacks to at most 1 MiB.
pub const MAX_FRAME_BYTES: u32 = 1 << 16;
/// The most frames a stack may declare.
pub const MAX_STACK: u32 = 16;

/// `frame_len` and `stack` as sizes, when they are within the bounds a sequence from the
/// wire may declare.
fn sizes(frame_len: u32, stack: u32) -> Result<(usize, usize), String> {
    if (1..=MAX_FRAME_BYTES).contains(&frame_len) && (1..=MAX_STACK).contains(&stack) {
        Ok((frame_len as usize, stack as usize))
    } else {
        Err(format!(
            "frames of {frame_len} bytes in stacks of {stack} (at most {MAX_FRAME_BYTES} and {MAX_STACK})"
        ))
    }
}

/// What a step whose stack is `observation` carries, given the stack of the step recorded
/// before it (`None` for a first step): only the newest frame when that stack, shifted by
/// one frame, leads to this one; the whole stack otherwise. The second value says which.
fn carried<'a>(previous: Option<&[u8]>, observation: &'a [u8], frame: usize) -> (&'a [u8], bool) {
    let older = observation.len() - frame;
    match previous {
        Some(p) if p[p.len() - older..] == observation[..older] => (&observation[older..], false),
        _ => (observation, true),
    }
}

/// The stacked observations of a segment's steps, oldest frame first in each stack.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct FrameSequence {
    /// Bytes of one frame (height × width); 0 for an env without observation.
    pub frame_len: u32,
    /// Frames per stack.
    pub stack: u32,
    /// Per step: the step carries its whole stack, not only its newest frame.
    pub whole: Vec<bool>,
    /// The carried frames, step after step.
    pub bytes: Vec<u8>,
}

impl FrameSequence {
    /// An empty sequence for observations of `shape` (channels, height, width), as an env's
    /// `observation_shape` gives it.
    pub fn of_shape([channels, height, width]: [usize; 3]) -> Self {
        FrameSequence::new(height * width, channels)
    }

    /// An empty sequence of stacks of `stack` frames of `frame_len` bytes.
    pub fn new(frame_len: usize, stack: usize) -> Self {
        FrameSequence {
            frame_len: frame_len as u32,
            stack: stack as u32,
            ..FrameSequence::default()
        }
    }

    /// Steps recorded.
    pub fn len(&self) -> usize {
        self.whole.len()
    }

    /// No step recorded.
    pub fn is_empty(&self) -> bool {
        self.whole.is_empty()
    }

    fn stack_bytes(&self) -> usize {
        self.frame_len as usize * self.stack as usize
    }

    /// Records the next step's stack `observation` (`stack` frames, oldest first): only
    /// its newest frame when the frames carried so far end in its older ones.
    ///
    /// # Panics
    /// If `observation` is not one stack.
    pub fn push(&mut self, observation: &[u8]) {
        assert_eq!(observation.len(), self.stack_bytes(), "one stack of frames");
        // The carried bytes end in the last step's stack.
        let previous = (!self.is_empty()).then_some(self.bytes.as_slice());
        let (carried, whole) = carried(previous, observation, self.frame_len as usize);
        self.bytes.extend_from_slice(carried);
        self.whole.push(whole);
    }

    /// Each step's stack in order, as slices of the carried bytes; an error names what
    /// does not add up in a sequence from the wire.
    pub fn stacks(&self) -> Result<Vec<&[u8]>, String> {
        if self.is_empty() && self.bytes.is_empty() {
            return Ok(Vec::new());
        }
        let (frame, stack) = sizes(self.frame_len, self.stack)?;
        let whole = frame * stack;
        let mut end = 0usize;
        let mut stacks = Vec::with_capacity(self.len());
        for (step, &w) in self.whole.iter().enumerate() {
            end += if w { whole } else { frame };
            if end < whole || end > self.bytes.len() {
                return Err(format!(
                    "step {step}'s stack is not in the {} bytes of frames",
                    self.bytes.len()
                ));
            }
            stacks.push(&self.bytes[end - whole..end]);
        }
        if end != self.bytes.len() {
            return Err(format!(
                "{} bytes of frames after the last step's",
                self.bytes.len() - end
            ));
        }
        Ok(stacks)
    }
}

/// A [`FrameSequence`] with each carried frame compressed on its own (LZ4, its length
/// prepended): how an episode's frames reach the buffer service and wait there for SL
/// windows. Mostly-black Atari frames shrink to a small fraction, and any window is read
/// without unpacking the rest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct PackedFrames {
    pub frame_len: u32,
    pub stack: u32,
    /// As [`FrameSequence::whole`].
    pub whole: Vec<bool>,
    /// The carried frames, each compressed.
    pub frames: Vec<Vec<u8>>,
}

/// Whether a packed frame says it unpacks to `frame_len` bytes (its prepended length), so
/// unpacking it allocates no more than that.
fn declares(packed: &[u8], frame_len: u32) -> bool {
    packed.len() >= 4 && packed[..4] == frame_len.to_le_bytes()
}

impl PackedFrames {
    /// Steps recorded.
    pub fn len(&self) -> usize {
        self.whole.len()
    }

    /// No step recorded.
    pub fn is_empty(&self) -> bool {
        self.whole.is_empty()
    }

    /// Bytes held, compressed.
    pub fn bytes(&self) -> usize {
        self.frames.iter().map(Vec::len).sum()
    }

    /// Where each step's stack ends, in frames.
    fn ends(&self) -> Vec<usize> {
        let mut end = 0;
        self.whole
            .iter()
            .map(|&w| {
                end += if w { self.stack as usize } else { 1 };
                end
            })
            .collect()
    }

    /// Checks that this holds the stacks of `steps` steps and that every frame says it
    /// unpacks to `frame_len` bytes; an error names what does not add up.
    pub fn check(&self, steps: usize) -> Result<(), String> {
        if self.len() != steps {
            return Err(format!("frames for {} steps of {steps}", self.len()));
        }
        if self.is_empty() {
            return Ok(());
        }
        sizes(self.frame_len, self.stack)?;
        let ends = self.ends();
        if ends[0] < self.stack as usize || ends.last() != Some(&self.frames.len()) {
            return Err(format!(
                "{} frames for the stacks of {steps} steps",
                self.frames.len()
            ));
        }
        if !self.frames.iter().all(|f| declares(f, self.frame_len)) {
            return Err(format!(
                "a frame that does not unpack to {} bytes",
                self.frame_len
            ));
        }
        Ok(())
    }

    /// Keeps the first `steps` steps.
    pub fn truncate(&mut self, steps: usize) {
        if steps < self.len() {
            let frames = self.ends()[..steps].last().copied().unwrap_or(0);
            self.whole.truncate(steps);
            self.frames.truncate(frames);
        }
    }

    /// The stacks of steps `range`, unpacked; an error for frames that do not unpack
    /// (call [`PackedFrames::check`] on frames from the wire first).
    pub fn window(&self, range: std::ops::Range<usize>) -> Result<FrameSequence, String> {
        let ends = self.ends();
        let (frame, stack) = sizes(self.frame_len, self.stack)?;
        let mut seq = FrameSequence::new(frame, stack);
        let mut observation = Vec::new();
        for step in range {
            let end = *ends
                .get(step)
                .ok_or_else(|| format!("no frames for step {step}"))?;
            let first = end
                .checked_sub(stack)
                .ok_or_else(|| format!("no whole stack for step {step}"))?;
            observation.clear();
            for f in self
                .frames
                .get(first..end)
                .ok_or("fewer frames than steps")?
            {
                if !declares(f, self.frame_len) {
                    return Err(format!("a frame that does not unpack to {frame} bytes"));
                }
                let unpacked = lz4_flex::decompress_size_prepended(f)
                    .map_err(|e| format!("a frame does not unpack: {e}"))?;
                if unpacked.len() != frame {
                    return Err(format!("a frame unpacks to {} bytes", unpacked.len()));
                }
                observation.extend_from_slice(&unpacked);
            }
            seq.push(&observation);
        }
        Ok(seq)
    }
}

/// Packs stacks as they come, by [`FrameSequence::push`]'s rule, compressing each carried
/// frame at once: a running episode's frames are held packed, not as thousands of stacks.
#[derive(Debug, Clone, Default)]
pub struct FramePacker {
    packed: PackedFrames,
    /// The last stack pushed, to see whether the next continues it.
    last: Vec<u8>,
}

impl FramePacker {
    /// A packer for observations of `shape` (channels, height, width), as an env's
    /// `observation_shape` gives it.
    pub fn of_shape([channels, height, width]: [usize; 3]) -> Self {
        FramePacker::new(height * width, channels)
    }

    /// A packer for stacks of `stack` frames of `frame_len` bytes.
    pub fn new(frame_len: usize, stack: usize) -> Self {
        FramePacker {
            packed: PackedFrames {
                frame_len: frame_len as u32,
                stack: stack as u32,
                ..PackedFrames::default()
            },
            last: Vec::new(),
        }
    }

    /// Records the next step's stack.
    ///
    /// # Panics
    /// If `observation` is not one stack.
    pub fn push(&mut self, observation: &[u8]) {
        let frame = self.packed.frame_len as usize;
        assert_eq!(
            observation.len(),
            frame * self.packed.stack as usize,
            "one stack of frames"
        );
        let previous = (!self.last.is_empty()).then_some(self.last.as_slice());
        let (carried, whole) = carried(previous, observation, frame);
        self.packed.frames.extend(
            carried
                .chunks_exact(frame)
                .map(lz4_flex::compress_prepend_size),
        );
        self.packed.whole.push(whole);
        self.last.clear();
        self.last.extend_from_slice(observation);
    }

    /// The frames packed so far; the packer starts over.
    pub fn take(&mut self) -> PackedFrames {
        self.last.clear();
        let empty = PackedFrames {
            frame_len: self.packed.frame_len,
            stack: self.packed.stack,
            ..PackedFrames::default()
        };
        std::mem::replace(&mut self.packed, empty)
    }
}

/// An episode's frames, on their own service: kept by the buffer service beside the
/// episode's steps (in memory only: not in its log or snapshots, nor in an actor's outbox),
/// so SL windows over its trajectories can carry o_t.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeFrames {
    pub actor: u32,
    pub env: u32,
    /// The episode's number, as in its [`crate::EpisodeHeader`].
    pub episode: u64,
    /// o_t before each step's action, one per step.
    pub frames: PackedFrames,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `seq`'s frames compressed one by one, as the packer should hold them.
    fn pack(seq: &FrameSequence) -> PackedFrames {
        PackedFrames {
            frame_len: seq.frame_len,
            stack: seq.stack,
            whole: seq.whole.clone(),
            frames: seq
                .bytes
                .chunks(seq.frame_len as usize)
                .map(lz4_flex::compress_prepend_size)
                .collect(),
        }
    }

    /// A stack of 3 frames of 2 bytes, frame i filled with `ids[i]`.
    fn stack(ids: [u8; 3]) -> Vec<u8> {
        ids.iter().flat_map(|&i| [i, i]).collect()
    }

    #[test]
    fn each_frame_is_carried_once_and_every_stack_comes_back() {
        let observations = vec![
            stack([1, 1, 1]), // an episode starts: its first frame three times
            stack([1, 1, 2]),
            stack([1, 2, 3]),
            stack([2, 3, 4]),
            stack([7, 7, 7]), // the next episode
            stack([7, 7, 8]),
            stack([9, 9, 9]), // after steps left out
        ];
        let mut seq = FrameSequence::new(2, 3);
        for o in &observations {
            seq.push(o);
        }
        assert_eq!(
            seq.whole,
            [true, false, false, false, true, false, true],
            "whole stacks only where the previous does not lead to it"
        );
        assert_eq!(seq.bytes.len(), (3 + 1 + 1 + 1 + 3 + 1 + 3) * 2);
        let stacks = seq.stacks().unwrap();
        assert_eq!(stacks.len(), observations.len());
        for (got, want) in stacks.iter().zip(&observations) {
            assert_eq!(got, want);
        }
    }

    #[test]
    fn a_malformed_sequence_is_refused_not_read_out_of_bounds() {
        let mut seq = FrameSequence::new(2, 3);
        seq.push(&stack([1, 2, 3]));
        seq.push(&stack([2, 3, 4]));
        let mut first_partial = seq.clone();
        first_partial.whole[0] = false;
        assert!(first_partial.stacks().unwrap_err().contains("step 0"));
        let mut short = seq.clone();
        short.bytes.pop();
        assert!(short.stacks().is_err());
        let mut long = seq.clone();
        long.bytes.push(0);
        assert!(long.stacks().unwrap_err().contains("after the last"));
        let mut no_size = seq.clone();
        no_size.frame_len = 0;
        assert!(no_size.stacks().is_err());
        assert_eq!(FrameSequence::default().stacks().unwrap().len(), 0);
    }

    #[test]
    fn packed_frames_give_back_any_window_and_refuse_garbage() {
        let observations: Vec<Vec<u8>> = (1..=6u8)
            .map(|t| stack([t.max(3) - 2, t.max(2) - 1, t]))
            .collect();
        let mut seq = FrameSequence::new(2, 3);
        for o in &observations {
            seq.push(o);
        }
        let packed = pack(&seq);
        packed.check(6).unwrap();
        let mut packer = FramePacker::new(2, 3);
        for o in &observations {
            packer.push(o);
        }
        assert_eq!(packer.take(), packed, "packed as they come, or all at once");
        assert!(packer.take().is_empty(), "the packer starts over");
        let window = packed.window(2..5).unwrap();
        let stacks = window.stacks().unwrap();
        assert_eq!(
            stacks,
            observations[2..5]
                .iter()
                .map(Vec::as_slice)
                .collect::<Vec<_>>()
        );
        assert!(window.whole[0], "a window starts with a whole stack");

        let mut short = packed.clone();
        short.truncate(4);
        short.check(4).unwrap();
        assert_eq!(
            short.window(3..4).unwrap().stacks().unwrap()[0],
            &observations[3][..]
        );
        assert!(short.window(3..5).is_err());

        assert!(packed.check(5).unwrap_err().contains("for 6 steps of 5"));
        let mut lying = packed.clone();
        lying.frames[0] = lz4_flex::compress_prepend_size(&[1, 2, 3]);
        assert!(lying.check(6).unwrap_err().contains("unpack to 2 bytes"));
        let mut missing = packed.clone();
        missing.frames.pop();
        assert!(missing.check(6).is_err());
        let mut corrupt = packed.clone();
        corrupt.frames[1].truncate(5);
        corrupt.check(6).unwrap();
        assert!(
            corrupt.window(0..2).is_err(),
            "a frame that does not unpack"
        );
    }
}
