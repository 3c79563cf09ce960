//! The simulation clock: integer ticks at the physics rate, and the rule by which
//! components running at their own rates are scheduled on it.

/// A simulation time in ticks of the physics step.
pub type Tick = u64;

/// When a periodic component (controller, recorder, later sensors) runs.
///
/// Rule (style.md §2.4, after MuJoCo's `interval`): sample k is due at tick
/// `ceil(k · physics_hz / rate_hz)`, computed from k and never by accumulating rounded
/// periods, so a 30 Hz sensor on a 1 kHz clock does not drift. A rate that divides the
/// physics rate gives exactly periodic ticks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    period_ticks: f64,
}

impl Schedule {
    /// A schedule for `rate_hz` on a clock of `physics_hz` (both > 0; rates above the physics
    /// rate are clamped to one sample per tick).
    pub fn new(rate_hz: f64, physics_hz: f64) -> Self {
        Self {
            period_ticks: (physics_hz / rate_hz).max(1.0),
        }
    }

    /// The tick at which sample `k` is due.
    pub fn tick_of(&self, k: u64) -> Tick {
        // The small tolerance keeps k·p exact for rates that divide the clock, where the
        // product of two decimal floats can land a hair above an integer.
        let t = (k as f64 * self.period_ticks - 1e-9).ceil();
        if t <= 0.0 { 0 } else { t as Tick }
    }

    /// Period in ticks (may be fractional).
    pub fn period_ticks(&self) -> f64 {
        self.period_ticks
    }

    /// Number of samples due in ticks `0..=last`.
    pub fn count_through(&self, last: Tick) -> u64 {
        let mut k = (last as f64 / self.period_ticks).floor() as u64;
        while self.tick_of(k + 1) <= last {
            k += 1;
        }
        while k > 0 && self.tick_of(k) > last {
            k -= 1;
        }
        k + 1
    }
}

/// Per-run cursor of a [`Schedule`]: which sample is next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ScheduleCursor {
    next_k: u64,
}

impl ScheduleCursor {
    /// True when a sample is due at `tick`; advances the cursor past it. Call once per tick,
    /// in increasing tick order.
    pub fn due(&mut self, schedule: &Schedule, tick: Tick) -> bool {
        if schedule.tick_of(self.next_k) <= tick {
            self.next_k += 1;
            // Skip samples that fall on the same tick (a rate above the clock's).
            while schedule.tick_of(self.next_k) <= tick {
                self.next_k += 1;
            }
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn due_ticks(rate: f64, hz: f64, through: Tick) -> Vec<Tick> {
        let s = Schedule::new(rate, hz);
        let mut c = ScheduleCursor::default();
        (0..=through).filter(|&t| c.due(&s, t)).collect()
    }

    #[test]
    fn dividing_rate_is_periodic() {
        assert_eq!(due_ticks(250.0, 1000.0, 12), vec![0, 4, 8, 12]);
    }

    #[test]
    fn mujoco_interval_example_period_2_5() {
        // dt = 1, period = 2.5 → samples at 0, 3, 5, 8, 10 (style.md §2.4).
        assert_eq!(due_ticks(1.0, 2.5, 10), vec![0, 3, 5, 8, 10]);
    }

    #[test]
    fn thirty_hz_on_kilohertz_does_not_drift() {
        let s = Schedule::new(30.0, 1000.0);
        // Sample 30 is exactly one second later.
        assert_eq!(s.tick_of(30), 1000);
        assert_eq!(s.tick_of(3000), 100_000);
        assert_eq!(s.count_through(1000), 31);
    }

    #[test]
    fn count_matches_cursor() {
        for (rate, hz, last) in [
            (50.0, 1000.0, 10_000),
            (30.0, 1000.0, 4321),
            (7.0, 240.0, 999),
        ] {
            assert_eq!(
                Schedule::new(rate, hz).count_through(last),
                due_ticks(rate, hz, last).len() as u64
            );
        }
    }
}
