//! Several transmitters, each with its own monitor and compensator.

use super::{CompensationError, Monitor, Update};
use crate::sensors::{Inclinometer, TiltSensorModel};
use std::borrow::Borrow;
use std::collections::BTreeMap;
use std::fmt::Display;

/// A measurement network: one [`Monitor`] (with its [`Compensator`](super::Compensator))
/// per transmitter, keyed by an id (`String` by default), iterated in id order. All
/// transmitters share one tilt-sensor model `S` (the inclinometer by default).
///
/// ```
/// # use wmps::compensation::*;
/// # use wmps::frames::{Rotation, H, T, I};
/// # use wmps::sensors::{Inclinometer, TiltSensorModel};
/// # let r_ti: Rotation<T, I> = Rotation::rx(0.001);
/// # let r_ht: Rotation<H, T> = Rotation::rz(0.3);
/// # let reading = Inclinometer::default().predict(&(r_ti * r_ht))?;
/// # let reference = ReferenceState { rotation: r_ht, reading, translation: None };
/// # let monitor = Monitor::new(Compensator::new(r_ti, None, reference, Default::default())?, Default::default())?;
/// let mut net: Network = Network::new();
/// net.insert("T1".to_string(), monitor);
/// let u = net.update("T1", 0.0, &reading)?;
/// assert_eq!(u.status, Status::Stable);
/// assert!(net.update("T9", 0.0, &reading).is_err());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Network<K: Ord = String, S: TiltSensorModel = Inclinometer> {
    monitors: BTreeMap<K, Monitor<S>>,
}

impl<K: Ord, S: TiltSensorModel> Default for Network<K, S> {
    fn default() -> Self {
        Self {
            monitors: BTreeMap::new(),
        }
    }
}

impl<K: Ord, S: TiltSensorModel> Network<K, S> {
    /// An empty network.
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds (or replaces, returning the old one) the monitor of transmitter `id`.
    pub fn insert(&mut self, id: K, monitor: Monitor<S>) -> Option<Monitor<S>> {
        self.monitors.insert(id, monitor)
    }
    /// Removes a transmitter.
    pub fn remove<Q: Ord + ?Sized>(&mut self, id: &Q) -> Option<Monitor<S>>
    where
        K: Borrow<Q>,
    {
        self.monitors.remove(id)
    }
    /// The monitor of a transmitter.
    pub fn get<Q: Ord + ?Sized>(&self, id: &Q) -> Option<&Monitor<S>>
    where
        K: Borrow<Q>,
    {
        self.monitors.get(id)
    }
    /// The monitor of a transmitter, mutable.
    pub fn get_mut<Q: Ord + ?Sized>(&mut self, id: &Q) -> Option<&mut Monitor<S>>
    where
        K: Borrow<Q>,
    {
        self.monitors.get_mut(id)
    }
    /// The transmitters, in id order.
    pub fn iter(&self) -> impl Iterator<Item = (&K, &Monitor<S>)> {
        self.monitors.iter()
    }
    /// Number of transmitters.
    pub fn len(&self) -> usize {
        self.monitors.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.monitors.is_empty()
    }

    /// Feeds one reading to transmitter `id` ([`Monitor::update`]).
    ///
    /// # Errors
    /// [`CompensationError::UnknownTransmitter`] when there is no such id.
    pub fn update<Q: Ord + Display + ?Sized>(
        &mut self,
        id: &Q,
        time: f64,
        reading: &S::Reading,
    ) -> Result<Update<S::Reading>, CompensationError>
    where
        K: Borrow<Q>,
    {
        match self.monitors.get_mut(id) {
            Some(m) => Ok(m.update(time, reading)),
            None => Err(CompensationError::UnknownTransmitter { id: id.to_string() }),
        }
    }
}
