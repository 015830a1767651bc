//! A thread-safe cache of compiled morphologies, by design point and by
//! content hash, so that a repeated morphology costs no recompilation.
//!
//! The point key is the exact bit pattern of its values (a design point is
//! a deterministic function of the searcher's state, so equal points are
//! bit-equal). Two points that give the same model (the hash) share one
//! `Arc<CompiledRobot>`, and the initial design's own compiled robot is
//! returned for the centre point when their hashes agree; the env reuses
//! its model copy whenever the robot (pointer or hash) is unchanged, and its
//! fall cache is keyed by hash, hence per morphology.
//!
//! Concurrent requests for one point compile it once: the second waits for
//! the first. The cache holds every morphology it compiled unless a capacity
//! is set ([`MorphologyCache::with_capacity`]), then the oldest are dropped
//! first (robots still in use elsewhere live on through their `Arc`).

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use super::design_space::DesignSpace;
use super::store::MorphologyStore;
use crate::error::Result;
use crate::robot::CompiledRobot;

type Slot = Arc<Mutex<Option<Arc<CompiledRobot>>>>;

#[derive(Default)]
struct Inner {
    by_point: HashMap<Vec<u64>, Slot>,
    order: VecDeque<Vec<u64>>,
    by_hash: HashMap<String, Arc<CompiledRobot>>,
}

/// Counters of a [`MorphologyCache`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    /// Morphologies compiled.
    pub compiles: usize,
    /// Requests answered without compiling.
    pub hits: usize,
    /// Points held.
    pub points: usize,
}

/// Compiled morphologies of one design space (see the module docs).
pub struct MorphologyCache {
    space: Arc<DesignSpace>,
    store: Option<MorphologyStore>,
    capacity: Option<usize>,
    inner: Mutex<Inner>,
    compiles: AtomicUsize,
    hits: AtomicUsize,
}

impl std::fmt::Debug for MorphologyCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MorphologyCache")
            .field("robot", &self.space.profile().name)
            .field("stats", &self.stats())
            .finish_non_exhaustive()
    }
}

impl MorphologyCache {
    /// An empty cache over `space`.
    pub fn new(space: Arc<DesignSpace>) -> Self {
        Self {
            space,
            store: None,
            capacity: None,
            inner: Mutex::new(Inner::default()),
            compiles: AtomicUsize::new(0),
            hits: AtomicUsize::new(0),
        }
    }

    /// A cache over the design space of `robot`, holding `robot` itself (the
    /// centre point resolves to it when MuJoCo writes the same model).
    pub fn for_robot(robot: Arc<CompiledRobot>) -> Result<Self> {
        let cache = Self::new(Arc::new(DesignSpace::for_robot(&robot)?));
        cache.lock().by_hash.insert(robot.hash.clone(), robot);
        Ok(cache)
    }

    /// Also writes every morphology compiled into `store` (`<hash>.xml`, once).
    pub fn with_store(mut self, store: MorphologyStore) -> Self {
        self.store = Some(store);
        self
    }

    /// Keeps at most `points` points (oldest dropped first).
    pub fn with_capacity(mut self, points: usize) -> Self {
        self.capacity = Some(points.max(1));
        self
    }

    /// The design space.
    pub fn space(&self) -> &Arc<DesignSpace> {
        &self.space
    }

    /// The store, if any.
    pub fn store(&self) -> Option<&MorphologyStore> {
        self.store.as_ref()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // A panic while holding the lock leaves the maps consistent (every
        // update is a single insert), so a poisoned lock is still usable.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The compiled morphology of `point`, compiled on first use.
    pub fn get_or_compile(&self, point: &[f64]) -> Result<Arc<CompiledRobot>> {
        self.space.validate(point)?;
        let key = key_of(point);
        let slot = {
            let mut inner = self.lock();
            match inner.by_point.get(&key) {
                Some(s) => s.clone(),
                None => {
                    let s: Slot = Arc::default();
                    inner.by_point.insert(key.clone(), s.clone());
                    inner.order.push_back(key.clone());
                    if let Some(cap) = self.capacity {
                        while inner.order.len() > cap {
                            if let Some(old) = inner.order.pop_front()
                                && let Some(slot) = inner.by_point.remove(&old)
                                // A slot being compiled right now is locked: skip it
                                // rather than wait while holding the map.
                                && let Some(r) = slot.try_lock().ok().and_then(|g| g.clone())
                            {
                                inner.by_hash.remove(&r.hash);
                            }
                        }
                    }
                    s
                }
            }
        };
        // Only requests for this same point wait here.
        let mut guard = slot.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(r) = guard.as_ref() {
            self.hits.fetch_add(1, Ordering::Relaxed);
            return Ok(r.clone());
        }
        let robot = match &self.store {
            Some(store) => {
                let m = self.space.build(point)?;
                store.put(&m)?;
                m.robot
            }
            None => self.space.compile(point)?,
        };
        self.compiles.fetch_add(1, Ordering::Relaxed);
        let robot = self
            .lock()
            .by_hash
            .entry(robot.hash.clone())
            .or_insert(robot)
            .clone();
        *guard = Some(robot.clone());
        Ok(robot)
    }

    /// The morphology of `point` if it was compiled already.
    pub fn get(&self, point: &[f64]) -> Option<Arc<CompiledRobot>> {
        let slot = self.lock().by_point.get(&key_of(point))?.clone();
        slot.lock().ok().and_then(|g| g.clone())
    }

    /// The morphology with content hash `hash`, if held.
    pub fn by_hash(&self, hash: &str) -> Option<Arc<CompiledRobot>> {
        self.lock().by_hash.get(hash).cloned()
    }

    /// Counters.
    pub fn stats(&self) -> CacheStats {
        CacheStats {
            compiles: self.compiles.load(Ordering::Relaxed),
            hits: self.hits.load(Ordering::Relaxed),
            points: self.lock().by_point.len(),
        }
    }

    /// Drops every held morphology.
    pub fn clear(&self) {
        let mut inner = self.lock();
        inner.by_point.clear();
        inner.order.clear();
        inner.by_hash.clear();
    }
}

/// The exact bits of a point (−0 and +0 are one key).
fn key_of(point: &[f64]) -> Vec<u64> {
    point
        .iter()
        .map(|&v| if v == 0.0 { 0 } else { v.to_bits() })
        .collect()
}
