//! A run's expectations as JUnit XML, the form CI systems (GitLab, Jenkins, GitHub's test
//! reporters) show: one `<testsuite>` for the scene, one `<testcase>` per expectation with its
//! value and bound in the message, and a `run completed` case when the run stopped early. An
//! unmet expectation or an incomplete run is a `<failure>`, never an `<error>`: the scene ran,
//! and its result was measured.

use std::fmt::Write;

use super::report::Report;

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

impl Report {
    /// The report's expectations as a JUnit XML document.
    pub fn to_junit(&self) -> String {
        let stem = std::path::Path::new(&self.scene.file)
            .file_stem()
            .map_or_else(
                || self.scene.file.clone(),
                |s| s.to_string_lossy().into_owned(),
            );
        let tests = self.expectations.len() + usize::from(!self.completed);
        let failures =
            self.expectations.iter().filter(|e| !e.passed).count() + usize::from(!self.completed);
        let time = self.performance.wall_time_s;
        let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
        let _ = writeln!(
            s,
            "<testsuites name=\"medrob\" tests=\"{tests}\" failures=\"{failures}\" errors=\"0\" time=\"{time:.3}\">"
        );
        let _ = writeln!(
            s,
            "  <testsuite name=\"{}\" tests=\"{tests}\" failures=\"{failures}\" errors=\"0\" skipped=\"0\" time=\"{time:.3}\">",
            xml(&self.scene.name)
        );
        s.push_str("    <properties>\n");
        for (name, value) in [
            ("scene_file", self.scene.file.clone()),
            ("scene_hash", self.scene.hash.clone()),
            ("seed", self.seed.to_string()),
            ("final_state_digest", self.final_state_digest.clone()),
            ("medrob_version", self.medrob_version.clone()),
        ] {
            let _ = writeln!(
                s,
                "      <property name=\"{name}\" value=\"{}\"/>",
                xml(&value)
            );
        }
        s.push_str("    </properties>\n");
        let case = |s: &mut String, name: &str, failure: Option<String>| {
            let _ = write!(
                s,
                "    <testcase classname=\"{}\" name=\"{}\" time=\"0\"",
                xml(&stem),
                xml(name)
            );
            match failure {
                None => s.push_str("/>\n"),
                Some(m) => {
                    let _ = writeln!(
                        s,
                        ">\n      <failure type=\"expectation\" message=\"{0}\">{0}</failure>\n    </testcase>",
                        xml(&m)
                    );
                }
            }
        };
        for e in &self.expectations {
            let b = e.bound();
            let failure = (!e.passed).then(|| match e.value {
                Some(v) if !v.is_nan() => format!("value {} does not meet {b}", num(Some(v))),
                _ => format!("{} was not measured; expected {b}", e.metric),
            });
            case(&mut s, &b, failure);
        }
        if !self.completed {
            case(
                &mut s,
                "run completed",
                Some(format!(
                    "the run stopped early ({}) after {} ticks",
                    self.stop_reason.as_deref().unwrap_or("stopped"),
                    self.ticks_run
                )),
            );
        }
        s.push_str("  </testsuite>\n</testsuites>\n");
        s
    }
}
