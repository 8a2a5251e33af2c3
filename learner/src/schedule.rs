//! β of the SL loss (Table 2): 10 until the action-prediction accuracy first passes the
//! threshold, 1 from then on.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BetaSchedule {
    pub start: f32,
    pub end: f32,
    pub threshold: f32,
    /// The accuracy has passed the threshold once.
    pub switched: bool,
}

impl BetaSchedule {
    pub fn beta(&self) -> f32 {
        if self.switched { self.end } else { self.start }
    }

    /// Takes the SL accuracy of an update into account.
    pub fn observe(&mut self, sl_accuracy: f32) {
        if sl_accuracy > self.threshold {
            self.switched = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn switches_once_and_for_all() {
        let mut s = BetaSchedule {
            start: 10.0,
            end: 1.0,
            threshold: 0.85,
            switched: false,
        };
        s.observe(0.85);
        assert_eq!(s.beta(), 10.0);
        s.observe(0.9);
        assert_eq!(s.beta(), 1.0);
        s.observe(0.1);
        assert_eq!(s.beta(), 1.0);
    }
}
