//! A pixel env's observations o_t in a rollout segment, each frame carried once.
//!
//! Consecutive stacks share all but one frame, so a step whose stack is the previous step's
//! shifted by one frame carries only its newest frame; any other step (the segment's first,
//! an episode's first, a step after steps the segment leaves out) carries its whole stack.
//! Then the frames carried so far always end in the latest step's stack: every step's stack
//! is one contiguous slice of the bytes, read in place.

use serde::{Deserialize, Serialize};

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
        let (frame, whole) = (self.frame_len as usize, self.stack_bytes());
        assert_eq!(observation.len(), whole, "one stack of frames");
        let older = whole - frame;
        let continues =
            !self.is_empty() && self.bytes[self.bytes.len() - older..] == observation[..older];
        if continues {
            self.bytes.extend_from_slice(&observation[older..]);
        } else {
            self.bytes.extend_from_slice(observation);
        }
        self.whole.push(!continues);
    }

    /// Each step's stack in order, as slices of the carried bytes; an error names what
    /// does not add up in a sequence from the wire.
    pub fn stacks(&self) -> Result<Vec<&[u8]>, String> {
        let (frame, whole) = (self.frame_len as usize, self.stack_bytes());
        if self.is_empty() && self.bytes.is_empty() {
            return Ok(Vec::new());
        }
        if frame == 0 || self.stack == 0 {
            return Err(format!(
                "{} steps of frames of {} bytes in stacks of {}",
                self.len(),
                self.frame_len,
                self.stack
            ));
        }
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
