//! The runner's clocks: events at k / rate, computed from k so they never drift.

/// A clock that ticks at t_k = k / rate for k = 0, 1, 2, ...
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock {
    rate: f64,
    next: u64,
}

impl Clock {
    pub fn new(rate: f64) -> Clock {
        Clock { rate, next: 0 }
    }

    /// Time of the next tick, s.
    pub fn next_time(&self) -> f64 {
        self.next as f64 / self.rate
    }

    /// Index of the next tick.
    pub fn next_index(&self) -> u64 {
        self.next
    }

    pub fn advance(&mut self) {
        self.next += 1;
    }

    /// Whether the next tick lies at or before `t` (within a relative 1e-9 of a tick, so a
    /// tick that falls on a step boundary is not lost to rounding).
    pub fn due(&self, t: f64) -> bool {
        t >= self.due_from()
    }

    /// The earliest time at which the next tick is due.
    pub fn due_from(&self) -> f64 {
        self.next_time() - 1e-9 / self.rate
    }

    /// Moves past every tick at or before `t`.
    pub fn skip_past(&mut self, t: f64) {
        while self.due(t) {
            self.advance();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_do_not_drift() {
        let mut c = Clock::new(44_100.0);
        for _ in 0..1_000_000 {
            c.advance();
        }
        let expected = 1_000_000.0 / 44_100.0;
        assert!(
            (c.next_time() - expected).abs() < 1e-12,
            "{}",
            c.next_time()
        );
    }

    #[test]
    fn tick_on_a_boundary_is_due() {
        let c = Clock::new(10.0);
        let mut c2 = c;
        c2.advance();
        // 0.1 computed as 3 × (1/30) rounds below 0.1 in binary; the tick is still due.
        assert!(c2.due(3.0 * (1.0 / 30.0)));
        assert!(!c2.due(0.099));
    }
}
