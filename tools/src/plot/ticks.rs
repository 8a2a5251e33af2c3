//! Axis ticks at round numbers and their labels.

/// A round step (1, 2, 2.5 or 5 times a power of ten) that splits `range` into about `target`
/// intervals. A non-positive or non-finite range gives 1.
pub fn nice_step(range: f64, target: usize) -> f64 {
    if !(range.is_finite() && range > 0.0) {
        return 1.0;
    }
    let raw = range / target.max(1) as f64;
    let magnitude = 10f64.powf(raw.log10().floor());
    let normalised = raw / magnitude;
    let factor = [1.0, 2.0, 2.5, 5.0]
        .into_iter()
        .find(|&f| normalised <= f * (1.0 + 1e-9))
        .unwrap_or(10.0);
    factor * magnitude
}

/// The multiples of `step` inside `[lo, hi]` (with a little tolerance so an end that is itself a
/// multiple is not lost to rounding).
pub fn nice_ticks(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    if !(step > 0.0 && lo.is_finite() && hi.is_finite()) || hi < lo {
        return Vec::new();
    }
    let eps = step * 1e-6;
    let first = ((lo - eps) / step).ceil() as i64;
    let last = ((hi + eps) / step).floor() as i64;
    (first..=last).map(|k| clean(k as f64 * step)).collect()
}

/// Formats a tick value: with a k / M / G suffix from a thousand up (so 1 500 000 is "1.5M"),
/// with as many decimals as `step` needs and no trailing zeros.
pub fn format_tick(value: f64, step: f64) -> String {
    let (unit, suffix) = match value.abs() {
        v if v >= 1e9 => (1e9, "G"),
        v if v >= 1e6 => (1e6, "M"),
        v if v >= 1e3 => (1e3, "k"),
        _ => (1.0, ""),
    };
    let scaled_step = step.abs() / unit;
    let decimals = (0..=6usize)
        .find(|&d| {
            let shifted = scaled_step * 10f64.powi(d as i32);
            (shifted - shifted.round()).abs() < 1e-6 * shifted.max(1.0)
        })
        .unwrap_or(6);
    let mut text = format!("{:.*}", decimals, clean(value / unit));
    if text.contains('.') {
        text.truncate(text.trim_end_matches('0').trim_end_matches('.').len());
    }
    if text == "-0" {
        text = "0".to_string();
    }
    text + suffix
}

/// Drops the floating-point noise of `k * step` (0.30000000000000004 → 0.3) and negative zero.
fn clean(value: f64) -> f64 {
    if value == 0.0 {
        return 0.0;
    }
    let digits = 12 - value.abs().log10().ceil() as i32;
    let factor = 10f64.powi(digits.clamp(-300, 300));
    (value * factor).round() / factor
}
