//! Runs' expectations as JUnit XML, the form CI systems (GitLab, Jenkins, GitHub's test
//! reporters) show: one `<testsuite>` per run (the scene's, or each study point's, named
//! `study[index]`), one `<testcase>` per expectation with its value and bound in the message,
//! and a `run completed` case when the run stopped early or left no report. An unmet
//! expectation or an incomplete run is a `<failure>`, never an `<error>`: the scene ran, and
//! its result was measured.

use std::fmt::Write;

use super::report::{ExpectationResult, Report, SceneInfo};
use crate::study::PointRecord;

/// `s` as XML text or attribute value: the five markup characters as entities, and the
/// characters XML 1.0 cannot carry (controls other than tab and newlines) as U+FFFD.
fn xml(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\t' | '\n' | '\r' => out.push(c),
            c if (c as u32) < 0x20 || matches!(c, '\u{fffe}' | '\u{ffff}') => out.push('\u{fffd}'),
            c => out.push(c),
        }
    }
    out
}

/// A number as the report prints it; "unmeasured" for none or NaN.
fn num(v: Option<f64>) -> String {
    match v {
        Some(x) if !x.is_nan() => format!("{x}"),
        _ => "unmeasured".into(),
    }
}

/// The part of a report a JUnit test suite shows; read from a [`Report`] or back from a
/// report's JSON (`medrob sweep` gathers its points' reports from their folders).
#[derive(Clone, Debug, serde::Deserialize)]
pub struct Verdict {
    scene: SceneInfo,
    seed: u64,
    final_state_digest: String,
    medrob_version: String,
    expectations: Vec<ExpectationResult>,
    completed: bool,
    stop_reason: Option<String>,
    ticks_run: u64,
    performance: WallTime,
    #[serde(default)]
    study: Option<PointRecord>,
}

#[derive(Clone, Debug, serde::Deserialize)]
struct WallTime {
    wall_time_s: f64,
}

/// One test suite of a JUnit document: a run's verdict, or a study point that did not run
/// to a report (its worker crashed), shown as one failed `run completed` case.
#[derive(Clone, Debug)]
pub enum Suite {
    /// A run's expectations.
    Ran(Box<Verdict>),
    /// A study point without a report, and why.
    Crashed {
        /// The point.
        point: PointRecord,
        /// What happened (`killed by signal 9`, the last line it wrote).
        reason: String,
    },
}

impl Report {
    /// What the report's JUnit suite shows.
    pub fn verdict(&self) -> Verdict {
        Verdict {
            scene: self.scene.clone(),
            seed: self.seed,
            final_state_digest: self.final_state_digest.clone(),
            medrob_version: self.medrob_version.clone(),
            expectations: self.expectations.clone(),
            completed: self.completed,
            stop_reason: self.stop_reason.clone(),
            ticks_run: self.ticks_run,
            performance: WallTime {
                wall_time_s: self.performance.wall_time_s,
            },
            study: self.study.clone(),
        }
    }

    /// The report's expectations as a JUnit XML document.
    pub fn to_junit(&self) -> String {
        junit(&[Suite::Ran(Box::new(self.verdict()))])
    }
}

/// A testcase: passed (no message) or failed with `failure`.
struct Case {
    name: String,
    failure: Option<String>,
}

/// A suite's name, class name, properties, cases and time.
struct SuiteParts {
    name: String,
    classname: String,
    properties: Vec<(&'static str, String)>,
    cases: Vec<Case>,
    time_s: f64,
}

fn point_properties(p: &PointRecord) -> Vec<(&'static str, String)> {
    vec![
        ("study", p.study.clone()),
        ("study_index", p.index.to_string()),
        ("study_id", p.id.clone()),
        ("overrides", p.overrides.join(" ")),
    ]
}

impl Suite {
    fn parts(&self) -> SuiteParts {
        match self {
            Suite::Ran(v) => {
                let stem = std::path::Path::new(&v.scene.file).file_stem().map_or_else(
                    || v.scene.file.clone(),
                    |s| s.to_string_lossy().into_owned(),
                );
                let mut cases: Vec<Case> = v
                    .expectations
                    .iter()
                    .map(|e| {
                        let b = e.bound();
                        let failure = (!e.passed).then(|| match e.value {
                            Some(x) if !x.is_nan() => {
                                format!("value {} does not meet {b}", num(Some(x)))
                            }
                            _ => format!("{} was not measured; expected {b}", e.metric),
                        });
                        Case { name: b, failure }
                    })
                    .collect();
                if !v.completed {
                    cases.push(Case {
                        name: "run completed".into(),
                        failure: Some(format!(
                            "the run stopped early ({}) after {} ticks",
                            v.stop_reason.as_deref().unwrap_or("stopped"),
                            v.ticks_run
                        )),
                    });
                }
                let mut properties = vec![
                    ("scene_file", v.scene.file.clone()),
                    ("scene_hash", v.scene.hash.clone()),
                    ("seed", v.seed.to_string()),
                    ("final_state_digest", v.final_state_digest.clone()),
                    ("medrob_version", v.medrob_version.clone()),
                ];
                let (name, classname) = match &v.study {
                    Some(p) => {
                        properties.extend(point_properties(p));
                        (format!("{}[{}]", p.study, p.index), p.study.clone())
                    }
                    None => (v.scene.name.clone(), stem),
                };
                SuiteParts {
                    name,
                    classname,
                    properties,
                    cases,
                    time_s: v.performance.wall_time_s,
                }
            }
            Suite::Crashed { point, reason } => SuiteParts {
                name: format!("{}[{}]", point.study, point.index),
                classname: point.study.clone(),
                properties: point_properties(point),
                cases: vec![Case {
                    name: "run completed".into(),
                    failure: Some(format!("the run did not finish: {reason}")),
                }],
                time_s: 0.0,
            },
        }
    }
}

/// `suites` as one JUnit XML document.
pub fn junit(suites: &[Suite]) -> String {
    let parts: Vec<SuiteParts> = suites.iter().map(Suite::parts).collect();
    let tests: usize = parts.iter().map(|p| p.cases.len()).sum();
    let failures: usize = parts
        .iter()
        .map(|p| p.cases.iter().filter(|c| c.failure.is_some()).count())
        .sum();
    let time: f64 = parts.iter().map(|p| p.time_s).sum();
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        s,
        "<testsuites name=\"medrob\" tests=\"{tests}\" failures=\"{failures}\" errors=\"0\" time=\"{time:.3}\">"
    );
    for p in &parts {
        let n = p.cases.len();
        let f = p.cases.iter().filter(|c| c.failure.is_some()).count();
        let _ = writeln!(
            s,
            "  <testsuite name=\"{}\" tests=\"{n}\" failures=\"{f}\" errors=\"0\" skipped=\"0\" time=\"{:.3}\">",
            xml(&p.name),
            p.time_s
        );
        s.push_str("    <properties>\n");
        for (name, value) in &p.properties {
            let _ = writeln!(
                s,
                "      <property name=\"{name}\" value=\"{}\"/>",
                xml(value)
            );
        }
        s.push_str("    </properties>\n");
        for c in &p.cases {
            let _ = write!(
                s,
                "    <testcase classname=\"{}\" name=\"{}\" time=\"0\"",
                xml(&p.classname),
                xml(&c.name)
            );
            match &c.failure {
                None => s.push_str("/>\n"),
                Some(m) => {
                    let _ = writeln!(
                        s,
                        ">\n      <failure type=\"expectation\" message=\"{0}\">{0}</failure>\n    </testcase>",
                        xml(m)
                    );
                }
            }
        }
        s.push_str("  </testsuite>\n");
    }
    s.push_str("</testsuites>\n");
    s
}
