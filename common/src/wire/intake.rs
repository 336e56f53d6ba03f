//! What a loop process does with one wake-up's samples, as plain rules (no iceoryx2, so they
//! are tested here): answer only the newest of the samples accepted in a wake-up ([`Newest`]),
//! and count a peer's death only when the node registry confirms the claim ([`PeerDeaths`]).

/// Answer only the newest sample: of the samples accepted in one wake-up (in the order they
/// were taken, which the sequence check makes the order of their ticks), the last is the one
/// answered; each one a newer sample supersedes is handed back, for its timeline line (no
/// answer) and counted.
#[derive(Debug)]
pub struct Newest<T> {
    held: Option<T>,
    superseded: u64,
}

impl<T> Default for Newest<T> {
    fn default() -> Self {
        Newest {
            held: None,
            superseded: 0,
        }
    }
}

impl<T> Newest<T> {
    /// An accepted sample; returns the one it supersedes, if one was held.
    pub fn offer(&mut self, sample: T) -> Option<T> {
        let old = self.held.replace(sample);
        self.superseded += u64::from(old.is_some());
        old
    }

    /// The sample to answer (the newest offered since the last call), leaving none held.
    pub fn take(&mut self) -> Option<T> {
        self.held.take()
    }

    /// Samples superseded so far, never answered.
    pub fn superseded(&self) -> u64 {
        self.superseded
    }
}

/// A dead-notifier event is a claim any process can send: a death counts only when iceoryx2's
/// node registry shows a dead node on the channel; the others are counted as unconfirmed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PeerDeaths {
    /// Claims the registry confirmed.
    pub confirmed: u64,
    /// Claims it did not.
    pub unconfirmed: u64,
}

impl PeerDeaths {
    /// One claim of a death; `registry_shows_dead` is asked only for a claim.
    pub fn claim(&mut self, claimed: bool, registry_shows_dead: impl FnOnce() -> bool) {
        if !claimed {
            return;
        }
        if registry_shows_dead() {
            self.confirmed += 1;
        } else {
            self.unconfirmed += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_newest_of_a_wake_up_is_answered_and_each_older_one_handed_back_once() {
        let mut n = Newest::default();
        assert_eq!(n.take(), None::<u64>);
        assert_eq!(n.offer(3), None);
        assert_eq!(n.offer(4), Some(3));
        assert_eq!(n.offer(5), Some(4));
        assert_eq!(n.take(), Some(5));
        assert_eq!(n.take(), None);
        // A later wake-up with one sample supersedes nothing.
        assert_eq!(n.offer(6), None);
        assert_eq!(n.take(), Some(6));
        assert_eq!(n.superseded(), 2);
    }

    #[test]
    fn a_claimed_death_counts_only_when_the_registry_confirms_it() {
        let mut d = PeerDeaths::default();
        d.claim(false, || panic!("the registry is asked only for a claim"));
        d.claim(true, || true);
        d.claim(true, || false);
        d.claim(true, || false);
        assert_eq!(
            d,
            PeerDeaths {
                confirmed: 1,
                unconfirmed: 2
            }
        );
    }
}
