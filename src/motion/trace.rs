//! A recorded breathing trace (spec motion.md §2.1: recorded curves are irregular and
//! noisy): a CSV of time plus 1–3 axes, resampled to any clock by linear interpolation, and
//! looped or held at its end.
//!
//! Format: one sample per line, `t_s, a[, b[, c]]`, separated by commas (spaces around them
//! are ignored). Blank lines and lines starting with `#` are skipped. A first line whose
//! first field is not a number is a header. Every row has the first row's column count.

/// What happens after the trace's last sample.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum TraceEnd {
    /// Start again from the first sample: the period is the time from the first sample to
    /// the last.
    Loop,
    /// Keep the last sample's values.
    Hold,
}

/// Why a trace was refused, with the 1-based line (0 for the file as a whole).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("line {line}: {kind}")]
pub struct TraceError {
    /// 1-based line number, 0 when the problem is the whole file.
    pub line: usize,
    /// What is wrong.
    pub kind: TraceErrorKind,
}

/// The kinds of [`TraceError`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TraceErrorKind {
    /// No sample at all.
    #[error("the trace has no samples (a line `t_s, value` is needed)")]
    Empty,
    /// A field is not a finite number.
    #[error("column {column}: `{value}` is not a finite number")]
    BadNumber {
        /// 1-based column.
        column: usize,
        /// The field as written.
        value: String,
    },
    /// A row has a column count other than the first row's.
    #[error("{found} columns where the first row has {expected}")]
    Columns {
        /// Columns in the first row.
        expected: usize,
        /// Columns in this row.
        found: usize,
    },
    /// Too few or too many columns: time plus 1–3 axes.
    #[error("{found} columns: a trace has time plus 1 to 3 axes (2 to 4 columns)")]
    ColumnCount {
        /// Columns found.
        found: usize,
    },
    /// Time does not increase.
    #[error("time {t_s} s does not increase (the previous sample is at {previous_s} s)")]
    NotIncreasing {
        /// This row's time.
        t_s: f64,
        /// The previous row's time.
        previous_s: f64,
    },
    /// A value is outside the physical range.
    #[error("column {column}: {value} is outside ±{limit}")]
    OutOfRange {
        /// 1-based column.
        column: usize,
        /// The value.
        value: f64,
        /// The bound.
        limit: f64,
    },
}

/// Longest trace kept (samples).
pub const MAX_SAMPLES: usize = 2_000_000;

/// Largest |value| and |time| accepted: 1e6 (km in mm, 11 days in s).
pub const MAX_MAGNITUDE: f64 = 1e6;

/// A parsed trace: strictly increasing times and 1–3 values per sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    times_s: Vec<f64>,
    /// Row-major, `axes` values per sample.
    values: Vec<f64>,
    axes: usize,
    end: TraceEnd,
}

impl Trace {
    /// Parses the CSV text (see the module doc).
    pub fn parse(text: &str, end: TraceEnd) -> Result<Self, TraceError> {
        let mut times_s = Vec::new();
        let mut values = Vec::new();
        let mut axes = 0usize;
        let mut first_content = true;
        for (i, raw) in text.lines().enumerate() {
            let line_no = i + 1;
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let err = |kind| TraceError {
                line: line_no,
                kind,
            };
            if first_content {
                first_content = false;
                if fields[0].parse::<f64>().is_err() {
                    // A header names the columns; its count still sets the row width.
                    if !(2..=4).contains(&fields.len()) {
                        return Err(err(TraceErrorKind::ColumnCount {
                            found: fields.len(),
                        }));
                    }
                    axes = fields.len() - 1;
                    continue;
                }
            }
            if axes == 0 {
                if !(2..=4).contains(&fields.len()) {
                    return Err(err(TraceErrorKind::ColumnCount {
                        found: fields.len(),
                    }));
                }
                axes = fields.len() - 1;
            }
            if fields.len() != axes + 1 {
                return Err(err(TraceErrorKind::Columns {
                    expected: axes + 1,
                    found: fields.len(),
                }));
            }
            let mut row = [0.0; 4];
            for (c, f) in fields.iter().enumerate() {
                let v = f
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        err(TraceErrorKind::BadNumber {
                            column: c + 1,
                            value: crate::text::escape(f).into_owned(),
                        })
                    })?;
                if v.abs() > MAX_MAGNITUDE {
                    return Err(err(TraceErrorKind::OutOfRange {
                        column: c + 1,
                        value: v,
                        limit: MAX_MAGNITUDE,
                    }));
                }
                row[c] = v;
            }
            if let Some(&previous_s) = times_s.last()
                && !(row[0] > previous_s)
            {
                return Err(err(TraceErrorKind::NotIncreasing {
                    t_s: row[0],
                    previous_s,
                }));
            }
            if times_s.len() == MAX_SAMPLES {
                return Err(err(TraceErrorKind::OutOfRange {
                    column: 1,
                    value: (MAX_SAMPLES + 1) as f64,
                    limit: MAX_SAMPLES as f64,
                }));
            }
            times_s.push(row[0]);
            values.extend_from_slice(&row[1..=axes]);
        }
        if times_s.is_empty() {
            return Err(TraceError {
                line: 0,
                kind: TraceErrorKind::Empty,
            });
        }
        Ok(Self {
            times_s,
            values,
            axes,
            end,
        })
    }

    /// Axes per sample (1–3).
    pub fn axes(&self) -> usize {
        self.axes
    }

    /// Samples.
    pub fn len(&self) -> usize {
        self.times_s.len()
    }

    /// Never true: a trace has at least one sample.
    pub fn is_empty(&self) -> bool {
        self.times_s.is_empty()
    }

    /// Time of the first and the last sample (s).
    pub fn span_s(&self) -> (f64, f64) {
        (self.times_s[0], self.times_s[self.times_s.len() - 1])
    }

    /// The trace's time for simulation time t: before the first sample, the first; after
    /// the last, looped or held.
    fn local_time(&self, t: f64) -> f64 {
        let (t0, t1) = self.span_s();
        if !(t > t0) {
            return t0;
        }
        if t <= t1 {
            return t;
        }
        match self.end {
            TraceEnd::Hold => t1,
            TraceEnd::Loop if t1 > t0 => t0 + (t - t0).rem_euclid(t1 - t0),
            TraceEnd::Loop => t0,
        }
    }

    /// Axis `axis` at time t, linearly interpolated (axis beyond the trace's count reads
    /// the first axis, so a one-axis trace drives every axis).
    pub fn value(&self, axis: usize, t: f64) -> f64 {
        let a = if axis < self.axes { axis } else { 0 };
        let t = self.local_time(t);
        let k = self.times_s.partition_point(|&s| s <= t);
        let at = |i: usize| self.values[i * self.axes + a];
        if k == 0 {
            return at(0);
        }
        if k == self.times_s.len() {
            return at(k - 1);
        }
        let (ta, tb) = (self.times_s[k - 1], self.times_s[k]);
        let w = (t - ta) / (tb - ta);
        at(k - 1) + w * (at(k) - at(k - 1))
    }

    /// The sample times (s), strictly increasing.
    pub fn times(&self) -> &[f64] {
        &self.times_s
    }

    /// The value of `axis` at sample `i` (as recorded, no interpolation).
    pub fn sample(&self, i: usize, axis: usize) -> f64 {
        self.values[i * self.axes + axis.min(self.axes - 1)]
    }

    /// The smallest and largest value of an axis over the samples.
    pub fn range(&self, axis: usize) -> (f64, f64) {
        let a = if axis < self.axes { axis } else { 0 };
        self.values
            .iter()
            .skip(a)
            .step_by(self.axes)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_header_comments_and_interpolates() {
        let t = Trace::parse(
            "# a trace\nt_s, si_mm\n0, 0\n1, 10\n\n2, 0\n",
            TraceEnd::Hold,
        )
        .unwrap();
        assert_eq!((t.axes(), t.len()), (1, 3));
        assert_eq!(t.value(0, 0.25), 2.5);
        assert_eq!(t.value(2, 1.5), 5.0, "a one-axis trace drives every axis");
        assert_eq!(t.value(0, -3.0), 0.0);
        assert_eq!(t.value(0, 7.0), 0.0);
        assert_eq!(t.range(0), (0.0, 10.0));
    }

    #[test]
    fn loops_or_holds_at_the_end() {
        let text = "0,0,1\n1,10,2\n2,20,3\n";
        let l = Trace::parse(text, TraceEnd::Loop).unwrap();
        let h = Trace::parse(text, TraceEnd::Hold).unwrap();
        assert_eq!(l.axes(), 2);
        assert!((l.value(0, 2.5) - 5.0).abs() < 1e-12);
        assert!((l.value(1, 4.5) - 1.5).abs() < 1e-12);
        assert_eq!(h.value(0, 2.5), 20.0);
        assert_eq!(h.value(1, 1e9), 3.0);
        let one = Trace::parse("5, 3\n", TraceEnd::Loop).unwrap();
        assert_eq!(one.value(0, 100.0), 3.0);
    }

    #[test]
    fn malformed_traces_name_line_column_and_value() {
        let cases: [(&str, usize, &str); 9] = [
            ("", 0, "no samples"),
            ("# only a comment\nt,x\n", 0, "no samples"),
            ("0,1\n1,abc\n", 2, "`abc` is not a finite number"),
            ("0,1\n1,NaN\n", 2, "`NaN`"),
            ("0,1\n0,2\n", 2, "does not increase"),
            ("0,1\n1\n", 2, "1 columns where the first row has 2"),
            ("0,1,2\n1,2\n", 2, "2 columns where the first row has 3"),
            ("0,1,2,3,4\n", 1, "time plus 1 to 3 axes"),
            ("0,1\n1,1e7\n", 2, "outside"),
        ];
        for (text, line, want) in cases {
            let e = Trace::parse(text, TraceEnd::Hold).unwrap_err();
            assert_eq!(e.line, line, "{text:?}: {e}");
            assert!(e.to_string().contains(want), "{text:?}: {e}");
        }
    }
}
