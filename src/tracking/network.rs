//! Several transmitters tracked at once, and receivers positioned from the tracked
//! poses with their covariance.

use super::tracker::Tracker;
use super::types::{Epoch, TrackedPose, TrackerError};
use crate::network::positioning::Sighting;
use crate::sensors::{Inclinometer, SweepModel, TiltSensorModel};
use std::collections::BTreeMap;
use std::sync::Arc;

/// A network of transmitters, each with its [`Tracker`], keyed by the transmitter's id.
#[derive(Debug, Clone)]
pub struct TrackedNetwork<M: SweepModel, S: TiltSensorModel = Inclinometer> {
    trackers: BTreeMap<Arc<str>, Tracker<M, S>>,
}

impl<M: SweepModel, S: TiltSensorModel> Default for TrackedNetwork<M, S> {
    fn default() -> Self {
        Self {
            trackers: BTreeMap::new(),
        }
    }
}

impl<M: SweepModel, S: TiltSensorModel> TrackedNetwork<M, S> {
    /// An empty network.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds transmitter `id` with its tracker.
    ///
    /// # Errors
    /// [`TrackerError::DuplicateTransmitter`] for an id already in the network.
    pub fn insert(
        &mut self,
        id: impl Into<Arc<str>>,
        tracker: Tracker<M, S>,
    ) -> Result<(), TrackerError> {
        let id = id.into();
        if self.trackers.contains_key(&id) {
            return Err(TrackerError::DuplicateTransmitter { id: id.to_string() });
        }
        self.trackers.insert(id, tracker);
        Ok(())
    }

    /// Transmitter `id`'s epoch ([`Tracker::update`]).
    ///
    /// # Errors
    /// [`TrackerError::UnknownTransmitter`]; the tracker's errors.
    pub fn update(
        &mut self,
        id: &str,
        epoch: &Epoch<S::Reading>,
    ) -> Result<TrackedPose, TrackerError> {
        self.trackers
            .get_mut(id)
            .ok_or_else(|| TrackerError::UnknownTransmitter { id: id.into() })?
            .update(epoch)
    }

    /// Transmitter `id`'s tracker.
    pub fn get(&self, id: &str) -> Option<&Tracker<M, S>> {
        self.trackers.get(id)
    }

    /// The transmitters' ids and trackers, in id order.
    pub fn iter(&self) -> impl Iterator<Item = (&Arc<str>, &Tracker<M, S>)> {
        self.trackers.iter()
    }

    /// The number of transmitters.
    pub fn len(&self) -> usize {
        self.trackers.len()
    }

    /// Whether the network is empty.
    pub fn is_empty(&self) -> bool {
        self.trackers.is_empty()
    }

    /// A receiver's sighting by transmitter `id` at its tracked pose with the pose's
    /// covariance, for [`locate`](crate::network::positioning::locate): the pose's
    /// uncertainty is then carried into the receiver's position covariance.
    pub fn sighting<A>(&self, id: &str, angles: A) -> Option<Sighting<'_, A>> {
        let t = self.trackers.get(id)?;
        Some(Sighting {
            transmitter: t.model(),
            pose: *t.pose(),
            angles,
            pose_covariance: Some(*t.covariance()),
        })
    }
}
