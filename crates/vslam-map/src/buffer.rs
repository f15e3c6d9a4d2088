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
use vslam_ekf::LandmarkId;
use vslam_sensors::View;

use crate::{FeatureId, MapError};

/// Limits of the buffer.
#[derive(Debug, Clone, Copy, PartialEq)]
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
                name: "buffer.max_age_s",
                value: self.max_age_s,
                reason: "must be > 0",
            });
        }
        if self.max_entries == 0 {
            return Err(MapError::InvalidConfig {
                name: "buffer.max_entries",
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
    pub clone: Option<LandmarkId>,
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
    pub fn uses_clone(&self, clone: LandmarkId) -> bool {
        self.entries.iter().any(|e| e.clone == Some(clone))
    }
}
