//! The simulation clock: integer ticks at the physics rate, and the rule by which
//! components running at their own rates are scheduled on it.

/// A simulation time in ticks of the physics step.
pub type Tick = u64;

/// The one rule from time to ticks: a time of `seconds` on a clock of `physics_hz` falls due
/// at tick `ceil(seconds · physics_hz)`, with a 1e-9 tick tolerance so that a time that is a
/// whole number of steps (0.004 s at 1 kHz, whose product lands a hair above 4) is that tick.
/// Used for latencies, control periods, measurement times and the length of the run; the
/// same rule places the samples of a [`Schedule`]. Negative or NaN times give 0, huge ones
/// saturate (validation bounds them first).
pub fn ticks_at(seconds: f64, physics_hz: f64) -> Tick {
    let t = (seconds * physics_hz - 1e-9).ceil();
    if t > 0.0 { t as Tick } else { 0 }
}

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

    /// The tick at which sample `k` is due ([`ticks_at`] of k periods).
    pub fn tick_of(&self, k: u64) -> Tick {
        ticks_at(k as f64, self.period_ticks)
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

/// A value stamped with the tick it was measured (or sent) at and the tick it becomes
/// available at (style.md §6: a sample of tick t reaches its reader at t + latency).
#[derive(Clone, Debug, PartialEq)]
pub struct Stamped<T> {
    /// When it was measured or sent.
    pub measured_at: Tick,
    /// When it may be read: `measured_at + latency`.
    pub available_at: Tick,
    /// The value.
    pub value: T,
}

/// Values in flight, delivered in the order they were sent once `available_at ≤ now`
/// (latency 0: in the same tick). Nothing is ever dropped, however long the latency. Buffers
/// of delivered values can be handed back with [`Self::recycle`] and taken again with
/// [`Self::spare`], so a steady stream of `Vec`s allocates nothing per tick.
#[derive(Clone, Debug, PartialEq)]
pub struct LatencyQueue<T> {
    in_flight: std::collections::VecDeque<Stamped<T>>,
    spare: Vec<T>,
}

impl<T> Default for LatencyQueue<T> {
    fn default() -> Self {
        Self {
            in_flight: std::collections::VecDeque::new(),
            spare: Vec::new(),
        }
    }
}

impl<T> LatencyQueue<T> {
    /// Sends `value`, measured at `measured_at`, to arrive `latency` ticks later.
    pub fn push(&mut self, measured_at: Tick, latency: Tick, value: T) {
        self.in_flight.push_back(Stamped {
            measured_at,
            available_at: measured_at.saturating_add(latency),
            value,
        });
    }

    /// The oldest value available at `now`, if any.
    pub fn pop_due(&mut self, now: Tick) -> Option<Stamped<T>> {
        if self.in_flight.front()?.available_at <= now {
            self.in_flight.pop_front()
        } else {
            None
        }
    }

    /// Values in flight.
    pub fn len(&self) -> usize {
        self.in_flight.len()
    }

    /// Whether nothing is in flight.
    pub fn is_empty(&self) -> bool {
        self.in_flight.is_empty()
    }

    /// A buffer handed back earlier, to be filled and pushed again.
    pub fn spare(&mut self) -> Option<T> {
        self.spare.pop()
    }

    /// Hands back the buffer of a delivered value for reuse (at most a few are kept).
    pub fn recycle(&mut self, value: T) {
        if self.spare.len() < 4 {
            self.spare.push(value);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_rule_from_seconds_to_ticks() {
        for (s, hz, want) in [
            (0.004, 1000.0, 4),
            (0.002, 1000.0, 2),
            (0.0021, 1000.0, 3),
            (1.0 / 300.0, 1000.0, 4),
            (0.0, 1000.0, 0),
            (-1.0, 1000.0, 0),
            (10.0, 1000.0, 10_000),
            (0.1, 30.0, 3),
        ] {
            assert_eq!(ticks_at(s, hz), want, "{s} s at {hz} Hz");
        }
        assert_eq!(ticks_at(f64::NAN, 1000.0), 0);
    }

    /// MuJoCo's `SensorDelay` pattern (style.md §8): values 10, 20, 30, … sent at ticks
    /// 0, 1, 2, … are read back `latency` ticks later, each exactly once, in order.
    #[test]
    fn latency_queue_reads_the_value_sent_latency_ticks_before() {
        for latency in [0u64, 1, 2, 7] {
            let mut q = LatencyQueue::default();
            let mut read = Vec::new();
            for n in 0..20u64 {
                q.push(n, latency, 10 * (n + 1));
                while let Some(s) = q.pop_due(n) {
                    assert_eq!(s.available_at, s.measured_at + latency);
                    read.push((n, s.value));
                }
            }
            let want: Vec<(u64, u64)> =
                (latency..20).map(|n| (n, 10 * (n - latency + 1))).collect();
            assert_eq!(read, want, "latency {latency}");
            assert_eq!(q.len() as u64, latency);
        }
    }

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
