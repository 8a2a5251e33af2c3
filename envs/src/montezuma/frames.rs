//! The observation o_t of `MONTEZUMA.md` (OpenAI baselines' `MaxAndSkipEnv`, `WarpFrame`
//! and `FrameStack`): grey screens, the max of a step's last two, shrunk to 84 × 84 by
//! area averaging, the last four stacked.
//!
//! Written by hand: the grey conversion and the area resize must be OpenCV's
//! (`cvtColor(RGB2GRAY)`, `resize(INTER_AREA)`), which baselines use; the `image` crate's
//! filters are other kernels, and OpenCV itself is a system library the actor would need
//! only for these two loops.

/// The emulator's screen.
pub const SCREEN_HEIGHT: usize = 210;
pub const SCREEN_WIDTH: usize = 160;
pub const SCREEN: usize = SCREEN_HEIGHT * SCREEN_WIDTH;
/// The side of a shrunk frame, and how many of them o_t stacks.
pub const SIZE: usize = 84;
pub const STACK: usize = 4;
pub const FRAME: usize = SIZE * SIZE;

/// OpenCV's RGB → grey in fixed point: Y = 0.299 R + 0.587 G + 0.114 B, rounded.
pub fn grey(rgb: &[u8], out: &mut [u8]) {
    assert_eq!(
        rgb.len(),
        out.len() * 3,
        "grey: RGB needs three bytes per pixel"
    );
    const SHIFT: u32 = 14;
    const R: u32 = 4_899;
    const G: u32 = 9_617;
    const B: u32 = 1_868;
    for (px, y) in rgb.chunks_exact(3).zip(out.iter_mut()) {
        let v = R * u32::from(px[0]) + G * u32::from(px[1]) + B * u32::from(px[2]);
        *y = ((v + (1 << (SHIFT - 1))) >> SHIFT) as u8;
    }
}

/// `a` becomes the pixel-wise max of `a` and `b`.
pub fn max_into(a: &mut [u8], b: &[u8]) {
    for (x, &y) in a.iter_mut().zip(b) {
        *x = (*x).max(y);
    }
}

/// For each output index along one axis, the source indices it covers and their weights
/// (overlap lengths over the scale), as OpenCV's area resize computes them.
fn area_weights(src: usize, dst: usize) -> Vec<Vec<(usize, f32)>> {
    let scale = src as f64 / dst as f64;
    (0..dst)
        .map(|d| {
            let (start, end) = (d as f64 * scale, (d + 1) as f64 * scale);
            let mut taps = Vec::new();
            let mut s = start.floor() as usize;
            while (s as f64) < end && s < src {
                let overlap = (end.min(s as f64 + 1.0) - start.max(s as f64)).max(0.0);
                if overlap > 1e-9 {
                    taps.push((s, (overlap / scale) as f32));
                }
                s += 1;
            }
            taps
        })
        .collect()
}

/// Shrinks grey 210 × 160 screens to 84 × 84 by area averaging (OpenCV's `INTER_AREA`).
pub struct Shrink {
    rows: Vec<Vec<(usize, f32)>>,
    columns: Vec<Vec<(usize, f32)>>,
    /// One source row shrunk horizontally.
    row_buffer: Vec<f32>,
}

impl Default for Shrink {
    fn default() -> Self {
        Self {
            rows: area_weights(SCREEN_HEIGHT, SIZE),
            columns: area_weights(SCREEN_WIDTH, SIZE),
            row_buffer: vec![0.0; SIZE * SCREEN_HEIGHT],
        }
    }
}

impl Shrink {
    pub fn apply(&mut self, screen: &[u8], out: &mut [u8]) {
        assert_eq!(screen.len(), SCREEN, "shrink: a 210 × 160 screen");
        assert_eq!(out.len(), FRAME, "shrink: an 84 × 84 frame");
        for (y, row) in screen.chunks_exact(SCREEN_WIDTH).enumerate() {
            let shrunk = &mut self.row_buffer[y * SIZE..(y + 1) * SIZE];
            for (value, taps) in shrunk.iter_mut().zip(&self.columns) {
                *value = taps.iter().map(|&(x, w)| w * f32::from(row[x])).sum();
            }
        }
        for (out_row, taps) in out.chunks_exact_mut(SIZE).zip(&self.rows) {
            for (x, value) in out_row.iter_mut().enumerate() {
                let v: f32 = taps
                    .iter()
                    .map(|&(y, w)| w * self.row_buffer[y * SIZE + x])
                    .sum();
                *value = v.round_ties_even().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// The last [`STACK`] frames, oldest first.
#[derive(Clone)]
pub struct FrameStack {
    frames: Vec<u8>,
    /// Where the oldest frame starts, in frames.
    oldest: usize,
}

impl Default for FrameStack {
    fn default() -> Self {
        Self {
            frames: vec![0; FRAME * STACK],
            oldest: 0,
        }
    }
}

impl FrameStack {
    /// A new episode: every slot holds its first frame (baselines' `FrameStack.reset`).
    pub fn fill(&mut self, frame: &[u8]) {
        for slot in self.frames.chunks_exact_mut(FRAME) {
            slot.copy_from_slice(frame);
        }
        self.oldest = 0;
    }

    /// `frame` replaces the oldest.
    pub fn push(&mut self, frame: &[u8]) {
        self.frames[self.oldest * FRAME..(self.oldest + 1) * FRAME].copy_from_slice(frame);
        self.oldest = (self.oldest + 1) % STACK;
    }

    /// The newest frame.
    pub fn newest(&self) -> &[u8] {
        let at = (self.oldest + STACK - 1) % STACK;
        &self.frames[at * FRAME..(at + 1) * FRAME]
    }

    /// Frame `i` of the stack, 0 the oldest.
    pub fn frame(&self, i: usize) -> &[u8] {
        let at = (self.oldest + i) % STACK;
        &self.frames[at * FRAME..(at + 1) * FRAME]
    }

    /// o_t as 4 frames of 84 × 84 bytes, oldest first.
    pub fn write(&self, out: &mut [u8]) {
        assert_eq!(out.len(), FRAME * STACK, "observation: 4 × 84 × 84 bytes");
        for (i, slot) in out.chunks_exact_mut(FRAME).enumerate() {
            slot.copy_from_slice(self.frame(i));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_is_opencvs_weighting() {
        let mut out = [0u8; 4];
        grey(&[255, 255, 255, 0, 0, 0, 255, 0, 0, 0, 0, 255], &mut out);
        // 0.299 · 255 = 76.2, 0.114 · 255 = 29.1.
        assert_eq!(out, [255, 0, 76, 29]);
    }

    #[test]
    fn area_weights_cover_each_output_once() {
        for (src, dst) in [(SCREEN_HEIGHT, SIZE), (SCREEN_WIDTH, SIZE)] {
            let weights = area_weights(src, dst);
            for taps in &weights {
                let sum: f32 = taps.iter().map(|t| t.1).sum();
                assert!((sum - 1.0).abs() < 1e-5, "weights sum to {sum}");
            }
            // Every source pixel is used with its whole area.
            let mut used = vec![0.0f32; src];
            for taps in &weights {
                for &(s, w) in taps {
                    used[s] += w;
                }
            }
            let expected = dst as f32 / src as f32;
            assert!(used.iter().all(|u| (u - expected).abs() < 1e-5));
        }
        // 210 → 84 is 2.5 source rows per output: rows 0, 1 and half of 2.
        let rows = area_weights(SCREEN_HEIGHT, SIZE);
        assert_eq!(rows[0].len(), 3);
        assert!((rows[0][2].1 - 0.2).abs() < 1e-6);
    }

    #[test]
    fn shrinking_a_flat_screen_keeps_its_value_and_a_stripe_averages() {
        let mut shrink = Shrink::default();
        let mut out = vec![0u8; FRAME];
        shrink.apply(&vec![137u8; SCREEN], &mut out);
        assert!(out.iter().all(|&v| v == 137));
        // Rows 0 and 1 white, the rest black: output row 0 covers rows 0, 1 and half of 2.
        let mut screen = vec![0u8; SCREEN];
        screen[..2 * SCREEN_WIDTH].fill(255);
        shrink.apply(&screen, &mut out);
        assert!(out[..SIZE].iter().all(|&v| v == 204), "255 · 2 / 2.5");
        assert!(out[SIZE..].iter().all(|&v| v == 0));
    }

    #[test]
    fn the_stack_keeps_the_last_four_frames_oldest_first() {
        let mut stack = FrameStack::default();
        stack.fill(&[1; FRAME]);
        for v in 2..=5u8 {
            stack.push(&[v; FRAME]);
        }
        assert_eq!(stack.newest()[0], 5);
        let mut out = vec![0u8; FRAME * STACK];
        stack.write(&mut out);
        let firsts: Vec<u8> = out.chunks_exact(FRAME).map(|f| f[0]).collect();
        assert_eq!(firsts, [2, 3, 4, 5]);
    }
}
