//! Where step time goes ([`Profile`], `grainbox run --profile`).

use super::step::Simulation;
use crate::model::law::ContactLaw;
use std::time::Instant;

/// Wall-clock seconds spent in each section of the step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profile {
    /// predict, neighbours (check and rebuild), forces, correct; s.
    pub seconds: [f64; 4],
}

impl Profile {
    /// Section names, in the order of `seconds`.
    pub const SECTIONS: [&'static str; 4] = ["predict", "neighbours", "forces", "correct"];
}

impl<L: ContactLaw> Simulation<L> {
    #[inline]
    pub(super) fn lap(&mut self, clock: &mut Option<Instant>, section: usize) {
        if let (Some(c), Some(p)) = (clock.as_mut(), self.profile.as_mut()) {
            let now = Instant::now();
            p.seconds[section] += (now - *c).as_secs_f64();
            *c = now;
        }
    }
}
