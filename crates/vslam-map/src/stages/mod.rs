//! The stages of a step, in the order [`Slam::step`](crate::Slam::step) runs them:
//! predict → associate → recover → select (the budget, then the consensus test) → update
//! → retire → initialize. Each takes what it reads and the parts of the state it changes,
//! and returns a typed result; the step's report is assembled from those results.

pub(crate) mod associate;
pub(crate) mod consensus;
pub(crate) mod initialize;
pub(crate) mod predict;
pub(crate) mod recover;
pub(crate) mod retire;
pub(crate) mod select;
pub(crate) mod update;

use crate::config::SlamConfig;

/// What every stage reads: the sensor model, the configuration and the χ² gate threshold
/// of one observation.
pub(crate) struct Context<'a, O> {
    pub(crate) sensor: &'a O,
    pub(crate) config: &'a SlamConfig,
    pub(crate) gate: f64,
}

impl<'a, O> Context<'a, O> {
    pub(crate) fn new(sensor: &'a O, config: &'a SlamConfig, gate: f64) -> Self {
        Self {
            sensor,
            config,
            gate,
        }
    }
}

impl<O> Clone for Context<'_, O> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<O> Copy for Context<'_, O> {}
