//! Pixel drawing on an RGB image: filled rectangles, anti-aliased strokes and translucent fills
//! between two polylines, all limited to a clip rectangle so curves never spill over a plot's
//! frame.

use image::{Rgb, RgbImage};

/// An axis-aligned pixel rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Rect {
    pub x: i64,
    pub y: i64,
    pub w: i64,
    pub h: i64,
}

impl Rect {
    pub fn right(&self) -> i64 {
        self.x + self.w
    }

    pub fn bottom(&self) -> i64 {
        self.y + self.h
    }

    fn contains(&self, x: i64, y: i64) -> bool {
        x >= self.x && x < self.right() && y >= self.y && y < self.bottom()
    }
}

/// `fg` laid over `bg` with opacity `alpha` (0 keeps `bg`, 1 gives `fg` exactly).
pub(crate) fn mix(bg: Rgb<u8>, fg: Rgb<u8>, alpha: f64) -> Rgb<u8> {
    let alpha = alpha.clamp(0.0, 1.0);
    Rgb(std::array::from_fn(|i| {
        (f64::from(bg.0[i]) * (1.0 - alpha) + f64::from(fg.0[i]) * alpha).round() as u8
    }))
}

/// An image being drawn on.
pub(crate) struct Canvas {
    image: RgbImage,
    clip: Rect,
}

impl Canvas {
    pub fn new(width: u32, height: u32, background: Rgb<u8>) -> Self {
        Canvas {
            image: RgbImage::from_pixel(width, height, background),
            clip: Self::full(width, height),
        }
    }

    fn full(width: u32, height: u32) -> Rect {
        Rect {
            x: 0,
            y: 0,
            w: i64::from(width),
            h: i64::from(height),
        }
    }

    pub fn into_image(self) -> RgbImage {
        self.image
    }

    /// Restricts drawing to `clip` (within the image); `None` allows the whole image again.
    pub fn set_clip(&mut self, clip: Option<Rect>) {
        self.clip = clip.unwrap_or_else(|| Self::full(self.image.width(), self.image.height()));
    }

    /// Lays `colour` over the pixel at `(x, y)` with opacity `alpha`, if it is inside the clip.
    pub fn blend(&mut self, x: i64, y: i64, colour: Rgb<u8>, alpha: f64) {
        let inside_image = x >= 0
            && y >= 0
            && x < i64::from(self.image.width())
            && y < i64::from(self.image.height());
        if alpha <= 0.0 || !inside_image || !self.clip.contains(x, y) {
            return;
        }
        let pixel = self.image.get_pixel_mut(x as u32, y as u32);
        *pixel = mix(*pixel, colour, alpha);
    }

    pub fn fill_rect(&mut self, rect: Rect, colour: Rgb<u8>) {
        for y in rect.y..rect.bottom() {
            for x in rect.x..rect.right() {
                self.blend(x, y, colour, 1.0);
            }
        }
    }

    /// Draws the polyline through `points` (pixel coordinates, pixel centres at +0.5) with the
    /// given line width. Coverage is the maximum over all segments rather than accumulated, so
    /// joints between segments are not darker than the rest of the line.
    pub fn stroke(&mut self, points: &[(f64, f64)], width: f64, colour: Rgb<u8>) {
        let Some(&first) = points.first() else {
            return;
        };
        let half = width / 2.0;
        let reach = half + 1.0;
        let (mut x0, mut y0, mut x1, mut y1) = (first.0, first.1, first.0, first.1);
        for &(x, y) in points {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        let left = ((x0 - reach).floor() as i64).max(self.clip.x);
        let top = ((y0 - reach).floor() as i64).max(self.clip.y);
        let right = ((x1 + reach).ceil() as i64).min(self.clip.right());
        let bottom = ((y1 + reach).ceil() as i64).min(self.clip.bottom());
        if left >= right || top >= bottom {
            return;
        }
        let cols = (right - left) as usize;
        let mut coverage = vec![0f64; cols * (bottom - top) as usize];

        // A lone point is drawn as a zero-length segment, i.e. a dot.
        let segments: Vec<_> = if points.len() == 1 {
            vec![(first, first)]
        } else {
            points.windows(2).map(|w| (w[0], w[1])).collect()
        };
        for (a, b) in segments {
            let sx0 = ((a.0.min(b.0) - reach).floor() as i64).max(left);
            let sx1 = ((a.0.max(b.0) + reach).ceil() as i64).min(right);
            let sy0 = ((a.1.min(b.1) - reach).floor() as i64).max(top);
            let sy1 = ((a.1.max(b.1) + reach).ceil() as i64).min(bottom);
            for py in sy0..sy1 {
                for px in sx0..sx1 {
                    let d = distance_to_segment((px as f64 + 0.5, py as f64 + 0.5), a, b);
                    let c = (half + 0.5 - d).clamp(0.0, 1.0);
                    let cell = &mut coverage[(py - top) as usize * cols + (px - left) as usize];
                    *cell = cell.max(c);
                }
            }
        }
        for py in top..bottom {
            for px in left..right {
                let c = coverage[(py - top) as usize * cols + (px - left) as usize];
                self.blend(px, py, colour, c);
            }
        }
    }

    /// Fills, with opacity `alpha`, the area between two polylines sampled at the same
    /// increasing x positions (`edges` holds `(x, y_a, y_b)` in pixel coordinates).
    pub fn fill_between(&mut self, edges: &[(f64, f64, f64)], colour: Rgb<u8>, alpha: f64) {
        let (Some(first), Some(last)) = (edges.first(), edges.last()) else {
            return;
        };
        let mut segment = 0;
        for px in first.0.floor() as i64..=last.0.ceil() as i64 {
            let cx = px as f64 + 0.5;
            while segment + 2 < edges.len() && edges[segment + 1].0 < cx {
                segment += 1;
            }
            let (ya, yb) = if edges.len() == 1 {
                (first.1, first.2)
            } else {
                let (l, r) = (edges[segment], edges[segment + 1]);
                if cx < l.0 || cx > r.0 {
                    continue;
                }
                let t = if r.0 > l.0 {
                    (cx - l.0) / (r.0 - l.0)
                } else {
                    0.0
                };
                (l.1 + (r.1 - l.1) * t, l.2 + (r.2 - l.2) * t)
            };
            let (y0, y1) = (ya.min(yb), ya.max(yb));
            for py in (y0 - 0.5).ceil() as i64..=(y1 - 0.5).floor() as i64 {
                self.blend(px, py, colour, alpha);
            }
        }
    }
}

fn distance_to_segment(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let length_sq = dx * dx + dy * dy;
    let t = if length_sq > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / length_sq).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a.0 + t * dx, a.1 + t * dy);
    ((p.0 - qx).powi(2) + (p.1 - qy).powi(2)).sqrt()
}
