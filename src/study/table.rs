//! A study's results as one table (`medrob sweep collect`): a row per run with its
//! parameters, seed, status, every metric and every expectation's pass/fail, and a summary
//! per parameter group over its seeds (mean, std, p95). Built from the runs' JSON files
//! alone, so it merges folders written by any worker, job array task or machine, in any
//! order: rows are sorted by the point's index.

use std::collections::{BTreeMap, BTreeSet};

use serde_json::Value;

/// A column's values (None is a null: a metric a run did not produce, a crashed run's).
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    /// 64-bit integers.
    Int(Vec<Option<i64>>),
    /// 64-bit floats.
    Float(Vec<Option<f64>>),
    /// Booleans.
    Bool(Vec<Option<bool>>),
    /// UTF-8 text.
    Text(Vec<Option<String>>),
}

impl Values {
    /// How many rows.
    pub fn len(&self) -> usize {
        match self {
            Values::Int(v) => v.len(),
            Values::Float(v) => v.len(),
            Values::Bool(v) => v.len(),
            Values::Text(v) => v.len(),
        }
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row `i` as CSV shows it (empty for a null; a float in its shortest form that
    /// reads back to the same bits, with an exponent when very small or large).
    pub fn cell(&self, i: usize) -> String {
        match self {
            Values::Int(v) => v[i].map(|x| x.to_string()).unwrap_or_default(),
            Values::Float(v) => v[i].map(|x| format!("{x:?}")).unwrap_or_default(),
            Values::Bool(v) => v[i].map(|x| x.to_string()).unwrap_or_default(),
            Values::Text(v) => v[i].clone().unwrap_or_default(),
        }
    }
}

/// A named column.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    /// `study`, `index`, …, `param:KEY`, `metric:NAME`, `pass:NAME`.
    pub name: String,
    /// Its values, one per row.
    pub values: Values,
}

/// Columns of one length.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    /// The columns, in order.
    pub columns: Vec<Column>,
}

impl Table {
    /// How many rows.
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.values.len())
    }

    /// The column named `name`.
    pub fn column(&self, name: &str) -> Option<&Values> {
        self.columns
            .iter()
            .find(|c| c.name == name)
            .map(|c| &c.values)
    }

    /// The table as CSV (RFC 4180: a header row, fields with commas, quotes or line breaks
    /// quoted).
    pub fn to_csv(&self) -> String {
        let quote = |s: &str| {
            if s.contains([',', '"', '\n', '\r']) {
                format!("\"{}\"", s.replace('"', "\"\""))
            } else {
                s.to_string()
            }
        };
        let mut out = String::new();
        let header: Vec<String> = self.columns.iter().map(|c| quote(&c.name)).collect();
        out.push_str(&header.join(","));
        out.push('\n');
        for i in 0..self.rows() {
            let row: Vec<String> = self
                .columns
                .iter()
                .map(|c| quote(&c.values.cell(i)))
                .collect();
            out.push_str(&row.join(","));
            out.push('\n');
        }
        out
    }
}

/// One run's JSON: its report (it ran) or its failure record (it crashed or could not
/// start).
#[derive(Clone, Debug)]
pub enum RunFile {
    /// `report.json`.
    Report(Value),
    /// `failure.json`.
    Failure(Value),
}

impl RunFile {
    fn point(&self) -> Option<&Value> {
        match self {
            RunFile::Report(v) => v.get("study"),
            RunFile::Failure(v) => v.get("point"),
        }
    }

    /// The point's index in its study.
    pub fn index(&self) -> Option<u64> {
        self.point()?.get("index")?.as_u64()
    }

    /// The point's id.
    pub fn id(&self) -> Option<&str> {
        self.point()?.get("id")?.as_str()
    }
}

/// A parameter's value read back from its TOML text, for typing its column.
#[derive(Clone, Debug, PartialEq)]
enum Param {
    Int(i64),
    Float(f64),
    Bool(bool),
    Text(String),
}

fn param(text: &str) -> Param {
    match text.parse::<toml::Value>() {
        Ok(toml::Value::Integer(i)) => Param::Int(i),
        Ok(toml::Value::Float(f)) => Param::Float(f),
        Ok(toml::Value::Boolean(b)) => Param::Bool(b),
        Ok(toml::Value::String(s)) => Param::Text(s),
        _ => Param::Text(text.to_string()),
    }
}

/// One column of parameters, typed by what all its values are.
fn param_column(name: String, cells: Vec<Option<Param>>) -> Column {
    let all = |f: fn(&Param) -> bool| cells.iter().flatten().all(f);
    let values = if all(|p| matches!(p, Param::Int(_))) {
        Values::Int(
            cells
                .iter()
                .map(|c| match c {
                    Some(Param::Int(i)) => Some(*i),
                    _ => None,
                })
                .collect(),
        )
    } else if all(|p| matches!(p, Param::Int(_) | Param::Float(_))) {
        Values::Float(
            cells
                .iter()
                .map(|c| match c {
                    Some(Param::Int(i)) => Some(*i as f64),
                    Some(Param::Float(f)) => Some(*f),
                    _ => None,
                })
                .collect(),
        )
    } else if all(|p| matches!(p, Param::Bool(_))) {
        Values::Bool(
            cells
                .iter()
                .map(|c| match c {
                    Some(Param::Bool(b)) => Some(*b),
                    _ => None,
                })
                .collect(),
        )
    } else {
        Values::Text(
            cells
                .iter()
                .map(|c| {
                    c.as_ref().map(|p| match p {
                        Param::Int(i) => i.to_string(),
                        Param::Float(f) => f.to_string(),
                        Param::Bool(b) => b.to_string(),
                        Param::Text(s) => s.clone(),
                    })
                })
                .collect(),
        )
    };
    Column { name, values }
}

/// The names of a report's expectation columns, in its order: `pass:METRIC`, and
/// `pass:METRIC#2` … for a metric with several.
fn expectation_names(report: &Value) -> Vec<(String, Option<bool>)> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    report
        .get("expectations")
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .map(|e| {
                    let metric = e.get("metric").and_then(Value::as_str).unwrap_or("?");
                    let n = seen.entry(metric.to_string()).or_insert(0);
                    *n += 1;
                    let name = if *n == 1 {
                        format!("pass:{metric}")
                    } else {
                        format!("pass:{metric}#{n}")
                    };
                    (name, e.get("passed").and_then(Value::as_bool))
                })
                .collect()
        })
        .unwrap_or_default()
}

/// The run's status: `passed`, `failed` (an expectation), `incomplete` (stopped early)
/// or `crashed`.
fn status(run: &RunFile) -> &'static str {
    match run {
        RunFile::Failure(_) => "crashed",
        RunFile::Report(r) => {
            if r.get("completed").and_then(Value::as_bool) != Some(true) {
                "incomplete"
            } else if r.get("passed").and_then(Value::as_bool) == Some(true) {
                "passed"
            } else {
                "failed"
            }
        }
    }
}

/// The table of `runs`, one row each, sorted by index (a run without one sorts last).
pub fn runs_table(runs: &[RunFile]) -> Table {
    let mut order: Vec<&RunFile> = runs.iter().collect();
    order.sort_by_key(|r| (r.index().unwrap_or(u64::MAX), r.id().map(str::to_string)));
    let point_str = |r: &RunFile, k: &str| {
        r.point()
            .and_then(|p| p.get(k))
            .and_then(Value::as_str)
            .map(str::to_string)
    };
    let mut cols = vec![
        Column {
            name: "study".into(),
            values: Values::Text(order.iter().map(|r| point_str(r, "study")).collect()),
        },
        Column {
            name: "index".into(),
            values: Values::Int(
                order
                    .iter()
                    .map(|r| r.index().and_then(|i| i64::try_from(i).ok()))
                    .collect(),
            ),
        },
        Column {
            name: "id".into(),
            values: Values::Text(order.iter().map(|r| point_str(r, "id")).collect()),
        },
        Column {
            name: "seed".into(),
            values: Values::Int(
                order
                    .iter()
                    .map(|r| {
                        let from_point = r
                            .point()
                            .and_then(|p| p.get("seed"))
                            .and_then(Value::as_i64);
                        match r {
                            RunFile::Report(v) => {
                                from_point.or_else(|| v.get("seed").and_then(Value::as_i64))
                            }
                            RunFile::Failure(_) => from_point,
                        }
                    })
                    .collect(),
            ),
        },
        Column {
            name: "status".into(),
            values: Values::Text(order.iter().map(|r| Some(status(r).to_string())).collect()),
        },
        Column {
            name: "passed".into(),
            values: Values::Bool(order.iter().map(|r| Some(status(r) == "passed")).collect()),
        },
    ];
    // Parameters in axis order (every point of a study has the same keys).
    let params_of = |r: &RunFile| -> Vec<(String, String)> {
        r.point()
            .and_then(|p| p.get("params"))
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|kv| {
                        let kv = kv.as_array()?;
                        Some((
                            kv.first()?.as_str()?.to_string(),
                            kv.get(1)?.as_str()?.to_string(),
                        ))
                    })
                    .collect()
            })
            .unwrap_or_default()
    };
    let mut keys: Vec<String> = Vec::new();
    for r in &order {
        for (k, _) in params_of(r) {
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
    }
    for k in &keys {
        let cells = order
            .iter()
            .map(|r| {
                params_of(r)
                    .into_iter()
                    .find(|(key, _)| key == k)
                    .map(|(_, v)| param(&v))
            })
            .collect();
        cols.push(param_column(format!("param:{k}"), cells));
    }
    let metrics: BTreeSet<String> = order
        .iter()
        .filter_map(|r| match r {
            RunFile::Report(v) => v.get("metrics").and_then(Value::as_object),
            RunFile::Failure(_) => None,
        })
        .flat_map(|m| m.keys().cloned())
        .collect();
    for m in &metrics {
        cols.push(Column {
            name: format!("metric:{m}"),
            values: Values::Float(
                order
                    .iter()
                    .map(|r| match r {
                        RunFile::Report(v) => v.get("metrics")?.get(m)?.as_f64(),
                        RunFile::Failure(_) => None,
                    })
                    .collect(),
            ),
        });
    }
    let per_run: Vec<Vec<(String, Option<bool>)>> = order
        .iter()
        .map(|r| match r {
            RunFile::Report(v) => expectation_names(v),
            RunFile::Failure(_) => Vec::new(),
        })
        .collect();
    let mut names: Vec<String> = Vec::new();
    for e in per_run.iter().flatten() {
        if !names.contains(&e.0) {
            names.push(e.0.clone());
        }
    }
    names.sort();
    for n in &names {
        cols.push(Column {
            name: n.clone(),
            values: Values::Bool(
                per_run
                    .iter()
                    .map(|es| es.iter().find(|(k, _)| k == n).and_then(|(_, p)| *p))
                    .collect(),
            ),
        });
    }
    let report_text = |key: &str| -> Vec<Option<String>> {
        order
            .iter()
            .map(|r| match r {
                RunFile::Report(v) => v.get(key).and_then(Value::as_str).map(str::to_string),
                RunFile::Failure(_) => None,
            })
            .collect()
    };
    cols.push(Column {
        name: "digest".into(),
        values: Values::Text(report_text("final_state_digest")),
    });
    // A report's stop reason, or a failure record's reason.
    let errors = report_text("stop_reason")
        .into_iter()
        .zip(&order)
        .map(|(e, r)| match r {
            RunFile::Failure(v) => Some(
                v.get("reason")
                    .and_then(Value::as_str)
                    .unwrap_or("crashed")
                    .to_string(),
            ),
            RunFile::Report(_) => e,
        })
        .collect();
    cols.push(Column {
        name: "error".into(),
        values: Values::Text(errors),
    });
    Table { columns: cols }
}

/// The p-quantile of sorted `xs` by linear interpolation between closest ranks (NumPy's
/// default, `pandas.Series.quantile`'s too).
fn quantile(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Per parameter group (the rows with equal parameters, over their seeds): the group's
/// parameters, its runs and passes, and per metric its mean, sample standard deviation
/// (n − 1; null for one run) and 95th percentile over the runs that produced it.
pub fn summary_table(runs: &Table) -> Table {
    let param_cols: Vec<&Column> = runs
        .columns
        .iter()
        .filter(|c| c.name.starts_with("param:"))
        .collect();
    let metric_cols: Vec<&Column> = runs
        .columns
        .iter()
        .filter(|c| c.name.starts_with("metric:"))
        .collect();
    let key_of =
        |i: usize| -> Vec<String> { param_cols.iter().map(|c| c.values.cell(i)).collect() };
    let mut groups: Vec<(Vec<String>, Vec<usize>)> = Vec::new();
    for i in 0..runs.rows() {
        let k = key_of(i);
        match groups.iter_mut().find(|(g, _)| *g == k) {
            Some((_, rows)) => rows.push(i),
            None => groups.push((k, vec![i])),
        }
    }
    let firsts: Vec<usize> = groups.iter().map(|(_, rows)| rows[0]).collect();
    let mut cols: Vec<Column> = param_cols
        .iter()
        .map(|c| Column {
            name: c.name.clone(),
            values: pick(&c.values, &firsts),
        })
        .collect();
    cols.push(Column {
        name: "runs".into(),
        values: Values::Int(groups.iter().map(|(_, r)| Some(r.len() as i64)).collect()),
    });
    let passed = runs.column("passed");
    cols.push(Column {
        name: "passed".into(),
        values: Values::Int(
            groups
                .iter()
                .map(|(_, rows)| {
                    Some(
                        rows.iter()
                            .filter(
                                |&&i| matches!(passed, Some(Values::Bool(v)) if v[i] == Some(true)),
                            )
                            .count() as i64,
                    )
                })
                .collect(),
        ),
    });
    for c in metric_cols {
        let Values::Float(v) = &c.values else {
            continue;
        };
        let stats: Vec<[Option<f64>; 3]> = groups
            .iter()
            .map(|(_, rows)| {
                let mut xs: Vec<f64> = rows
                    .iter()
                    .filter_map(|&i| v[i])
                    .filter(|x| x.is_finite())
                    .collect();
                if xs.is_empty() {
                    return [None; 3];
                }
                xs.sort_by(f64::total_cmp);
                let n = xs.len() as f64;
                let mean = xs.iter().sum::<f64>() / n;
                let std = (xs.len() > 1).then(|| {
                    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
                });
                [Some(mean), std, Some(quantile(&xs, 0.95))]
            })
            .collect();
        for (k, stat) in ["mean", "std", "p95"].iter().enumerate() {
            cols.push(Column {
                name: format!("{}:{stat}", c.name),
                values: Values::Float(stats.iter().map(|s| s[k]).collect()),
            });
        }
    }
    Table { columns: cols }
}

/// The rows `rows` of `v`.
fn pick(v: &Values, rows: &[usize]) -> Values {
    match v {
        Values::Int(x) => Values::Int(rows.iter().map(|&i| x[i]).collect()),
        Values::Float(x) => Values::Float(rows.iter().map(|&i| x[i]).collect()),
        Values::Bool(x) => Values::Bool(rows.iter().map(|&i| x[i]).collect()),
        Values::Text(x) => Values::Text(rows.iter().map(|&i| x[i].clone()).collect()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn report(index: u64, method: &str, seed: u64, err: f64, passed: bool) -> RunFile {
        RunFile::Report(json!({
            "study": { "study": "s", "index": index, "id": format!("id{index}"), "seed": seed,
                       "params": [["controller.prediction.method", format!("\"{method}\"")], ["a.latency_ms", "25"]] },
            "seed": seed, "completed": true, "passed": passed,
            "metrics": { "err_mm": err },
            "expectations": [{ "metric": "err_mm", "passed": passed }],
            "final_state_digest": "00ff",
        }))
    }

    #[test]
    fn rows_are_sorted_by_index_typed_and_summarised_per_group() {
        let runs = vec![
            report(3, "wlms", 2, 2.0, false),
            report(0, "none", 1, 1.0, true),
            RunFile::Failure(
                json!({ "point": { "study": "s", "index": 2, "id": "id2", "seed": 1,
                "params": [["controller.prediction.method", "\"wlms\""], ["a.latency_ms", "25"]] },
                "reason": "killed by signal 9" }),
            ),
            report(1, "none", 2, 3.0, true),
        ];
        let t = runs_table(&runs);
        assert_eq!(t.rows(), 4);
        assert_eq!(
            t.column("index"),
            Some(&Values::Int(vec![Some(0), Some(1), Some(2), Some(3)]))
        );
        assert_eq!(
            t.column("status"),
            Some(&Values::Text(
                ["passed", "passed", "crashed", "failed"]
                    .map(|s| Some(s.to_string()))
                    .to_vec()
            ))
        );
        assert_eq!(
            t.column("param:a.latency_ms"),
            Some(&Values::Int(vec![Some(25); 4]))
        );
        assert_eq!(
            t.column("metric:err_mm"),
            Some(&Values::Float(vec![Some(1.0), Some(3.0), None, Some(2.0)]))
        );
        assert_eq!(
            t.column("pass:err_mm"),
            Some(&Values::Bool(vec![
                Some(true),
                Some(true),
                None,
                Some(false)
            ]))
        );
        // The same runs in another order give the same table.
        let mut reversed = runs.clone();
        reversed.reverse();
        assert_eq!(runs_table(&reversed), t);
        let csv = t.to_csv();
        assert!(
            csv.starts_with(
                "study,index,id,seed,status,passed,param:controller.prediction.method,"
            ),
            "{csv}"
        );
        assert!(csv.contains("killed by signal 9"));
        let s = summary_table(&t);
        assert_eq!(s.rows(), 2);
        assert_eq!(s.column("runs"), Some(&Values::Int(vec![Some(2), Some(2)])));
        assert_eq!(
            s.column("passed"),
            Some(&Values::Int(vec![Some(2), Some(0)]))
        );
        let Some(Values::Float(mean)) = s.column("metric:err_mm:mean") else {
            panic!()
        };
        assert_eq!(mean, &vec![Some(2.0), Some(2.0)]);
        let Some(Values::Float(std)) = s.column("metric:err_mm:std") else {
            panic!()
        };
        assert!((std[0].unwrap() - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(std[1], None, "one run: no spread");
        let Some(Values::Float(p95)) = s.column("metric:err_mm:p95") else {
            panic!()
        };
        assert!((p95[0].unwrap() - 2.9).abs() < 1e-12);
    }
}
