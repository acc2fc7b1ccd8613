//! Stopping a frame before it finishes. The core has no threads, so it only defines the flag: a
//! scheduler (voxray-cpu's tiles, voxray-gpu's row bands) checks it between units of work and
//! returns [`Error::Cancelled`] instead of an image; whoever owns the flag (a Ctrl-C handler, a
//! viewer whose client left) sets it from another thread.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::{Error, Result};

/// A cancellation flag shared between the thread that renders and the one that may stop it.
#[derive(Debug, Default)]
pub struct Cancel(AtomicBool);

impl Cancel {
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks every render that checks this flag to stop at its next unit of work.
    pub fn cancel(&self) {
        // Relaxed is enough: the flag carries no data, and a check that misses the store by a
        // few nanoseconds only renders one more tile.
        self.0.store(true, Ordering::Relaxed);
    }

    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// `Err(Error::Cancelled)` once the flag is set.
    pub fn check(&self) -> Result<()> {
        if self.is_cancelled() {
            Err(Error::Cancelled)
        } else {
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flag_stays_set_once_cancelled() {
        let cancel = Cancel::new();
        assert!(cancel.check().is_ok());
        cancel.cancel();
        assert!(cancel.is_cancelled());
        assert!(matches!(cancel.check(), Err(Error::Cancelled)));
    }
}
