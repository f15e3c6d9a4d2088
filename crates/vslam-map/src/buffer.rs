//! The feature buffer: unmatched observations waiting for a second view (paper §IV.A
//! step 4). Each entry keeps the robot pose estimate and covariance at capture and, in the
//! cloned form, the id of the pose clone in the filter state.
//!
//! Policy: one entry per feature (its first usable sighting, which as the robot moves away
//! is the one with the most parallax); entries older than `max_age_s` are dropped; when the
//! buffer is full a *new* feature is refused (the entries already waiting keep their chance
//! to gather parallax instead of being churned out by every new sighting). Entries that
//! leave hand back their clone id so the caller can marginalize it.

use std::collections::VecDeque;

use nalgebra::Matrix3;
use vslam_ekf::BlockId;
use vslam_sensors::View;

use crate::{FeatureId, MapError};

/// Limits of the buffer.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BufferConfig {
    /// Entries older than this \[s\] are dropped.
    pub max_age_s: f64,
    /// At most this many entries; the oldest is dropped first.
    pub max_entries: usize,
}

impl Default for BufferConfig {
    fn default() -> Self {
        Self {
            max_age_s: 30.0,
            max_entries: 200,
        }
    }
}

impl BufferConfig {
    /// Checks the limits; errors name the field.
    pub fn validate(&self) -> Result<(), MapError> {
        if !(self.max_age_s > 0.0) {
            return Err(MapError::InvalidConfig {
                name: "init.buffer.max_age_s",
                value: self.max_age_s,
                reason: "must be > 0 (infinite: never expire)",
            });
        }
        if self.max_entries == 0 {
            return Err(MapError::InvalidConfig {
                name: "init.buffer.max_entries",
                value: 0.0,
                reason: "must be ≥ 1",
            });
        }
        Ok(())
    }
}

/// One buffered observation.
#[derive(Debug, Clone, PartialEq)]
pub struct BufferedObservation<S, const Z: usize> {
    /// What identifies the feature.
    pub feature: FeatureId,
    /// Step of capture.
    pub step: u64,
    /// Time of capture \[s\].
    pub time: f64,
    /// The view: the robot pose *estimate* at capture, the sensor setting, the measurement.
    pub view: View<S, Z>,
    /// The pose estimate's covariance at capture (used by the seed's form).
    pub pose_cov: Matrix3<f64>,
    /// The pose clone in the filter state (cloned form), if any.
    pub clone: Option<BlockId>,
    /// Later observations of the feature kept for replay, oldest first (see
    /// `PastPose::Cloned { replay_views }`).
    pub later: Vec<LaterView<S, Z>>,
}

/// A later observation of a buffered feature, kept with the clone of the pose it was
/// taken from.
#[derive(Debug, Clone, PartialEq)]
pub struct LaterView<S, const Z: usize> {
    /// Step of capture.
    pub step: u64,
    /// The view (pose estimate at capture, setting, measurement).
    pub view: View<S, Z>,
    /// The pose clone in the filter state.
    pub clone: BlockId,
}

impl<S, const Z: usize> BufferedObservation<S, Z> {
    /// Every clone the entry refers to: the first view's and the later views'.
    pub fn clones(&self) -> impl Iterator<Item = BlockId> + '_ {
        self.clone
            .into_iter()
            .chain(self.later.iter().map(|v| v.clone))
    }
}

/// The bounded buffer of unmatched observations.
#[derive(Debug, Clone)]
pub struct FeatureBuffer<S, const Z: usize> {
    config: BufferConfig,
    entries: VecDeque<BufferedObservation<S, Z>>,
}

impl<S: Clone, const Z: usize> FeatureBuffer<S, Z> {
    /// An empty buffer with these limits.
    pub fn new(config: BufferConfig) -> Result<Self, MapError> {
        config.validate()?;
        Ok(Self {
            config,
            entries: VecDeque::new(),
        })
    }

    /// The limits.
    pub fn config(&self) -> &BufferConfig {
        &self.config
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the buffer is empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The entries, oldest first.
    pub fn iter(&self) -> std::collections::vec_deque::Iter<'_, BufferedObservation<S, Z>> {
        self.entries.iter()
    }

    /// The entry of a feature, if buffered.
    pub fn get(&self, feature: FeatureId) -> Option<&BufferedObservation<S, Z>> {
        self.entries.iter().find(|e| e.feature == feature)
    }

    /// Whether a feature is buffered.
    pub fn contains(&self, feature: FeatureId) -> bool {
        self.get(feature).is_some()
    }

    /// Whether a new feature would be refused.
    pub fn is_full(&self) -> bool {
        self.entries.len() >= self.config.max_entries
    }

    /// Adds an entry, replacing the feature's previous entry. Returns the entries that left
    /// the buffer: the replaced one, or the new one itself if the buffer is full and the
    /// feature was not in it.
    pub fn push(&mut self, entry: BufferedObservation<S, Z>) -> Vec<BufferedObservation<S, Z>> {
        let replaced = self.take(entry.feature);
        if replaced.is_none() && self.is_full() {
            return vec![entry];
        }
        self.entries.push_back(entry);
        replaced.into_iter().collect()
    }

    /// Removes and returns a feature's entry.
    pub fn take(&mut self, feature: FeatureId) -> Option<BufferedObservation<S, Z>> {
        let i = self.entries.iter().position(|e| e.feature == feature)?;
        self.entries.remove(i)
    }

    /// Drops every entry older than `max_age_s` at time `now`; returns them.
    pub fn expire(&mut self, now: f64) -> Vec<BufferedObservation<S, Z>> {
        let mut gone = Vec::new();
        while let Some(front) = self.entries.front() {
            // Entries are kept in insertion (time) order, so the oldest is at the front.
            if now - front.time > self.config.max_age_s {
                gone.extend(self.entries.pop_front());
            } else {
                break;
            }
        }
        gone
    }

    /// Whether any entry still refers to this clone.
    pub fn uses_clone(&self, clone: BlockId) -> bool {
        self.entries.iter().any(|e| e.clones().any(|c| c == clone))
    }

    /// Appends a later view to a buffered feature, keeping at most `max` of them; returns
    /// the view that left (the oldest, when full), or the new one itself when the feature
    /// is not buffered or `max` is 0.
    pub fn add_later(
        &mut self,
        feature: FeatureId,
        view: LaterView<S, Z>,
        max: usize,
    ) -> Option<LaterView<S, Z>> {
        let Some(e) = self.entries.iter_mut().find(|e| e.feature == feature) else {
            return Some(view);
        };
        if max == 0 {
            return Some(view);
        }
        e.later.push(view);
        (e.later.len() > max).then(|| e.later.remove(0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vslam_geometry::Pose2;

    fn view(z: f64) -> View<(), 1> {
        View {
            pose: Pose2::identity(),
            setting: (),
            z: nalgebra::Vector1::new(z),
        }
    }

    fn entry(feature: u64, clone: u64) -> BufferedObservation<(), 1> {
        BufferedObservation {
            feature: FeatureId(feature),
            step: 1,
            time: 0.0,
            view: view(0.0),
            pose_cov: Matrix3::zeros(),
            clone: Some(BlockId(clone)),
            later: Vec::new(),
        }
    }

    fn later(step: u64, clone: u64) -> LaterView<(), 1> {
        LaterView {
            step,
            view: view(step as f64),
            clone: BlockId(clone),
        }
    }

    /// Later views are kept up to the limit, the oldest leaving first; a feature that is
    /// not buffered, or a limit of 0, hands the view back; clones of later views count as
    /// used.
    #[test]
    fn later_views_are_bounded_and_tracked() {
        let mut b = FeatureBuffer::new(BufferConfig::default()).unwrap();
        assert!(b.push(entry(7, 100)).is_empty());
        assert_eq!(b.add_later(FeatureId(7), later(2, 101), 2), None);
        assert_eq!(b.add_later(FeatureId(7), later(3, 102), 2), None);
        assert_eq!(
            b.add_later(FeatureId(7), later(4, 103), 2),
            Some(later(2, 101))
        );
        let e = b.get(FeatureId(7)).unwrap();
        assert_eq!(
            e.clones().collect::<Vec<_>>(),
            vec![BlockId(100), BlockId(102), BlockId(103)]
        );
        assert!(b.uses_clone(BlockId(103)) && !b.uses_clone(BlockId(101)));
        assert_eq!(
            b.add_later(FeatureId(8), later(5, 104), 2),
            Some(later(5, 104))
        );
        assert_eq!(
            b.add_later(FeatureId(7), later(5, 104), 0),
            Some(later(5, 104))
        );
        assert_eq!(b.get(FeatureId(7)).unwrap().later.len(), 2);
    }
}
