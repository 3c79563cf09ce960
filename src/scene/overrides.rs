//! `--set key.path=value` overrides, applied to the TOML document before it is parsed
//! (style.md §5.3), so untouched keys keep their positions for error messages.

use toml_edit::{DocumentMut, Item, Table, Value};

use crate::scene::keypath::{KeyPath, Seg};

/// One `--set` flag.
#[derive(Clone, Debug)]
pub struct Override {
    /// The flag as given, for messages.
    pub flag: String,
    /// Where to write.
    pub path: KeyPath,
    /// What to write.
    pub value: Value,
}

/// A `--set` flag that cannot be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--set {flag}: {message}")]
pub struct OverrideError {
    /// The flag as given.
    pub flag: String,
    /// What is wrong.
    pub message: String,
}

impl Override {
    /// The path to write: `controller.…` names the parameter table of the scene's one
    /// controller corrector (`task[i].motion_compensation.…`, control mode 3), so a
    /// researcher can switch a method off without looking up the task's index.
    /// Elements named by id (`robot[linac]`) become their indices.
    fn resolved(&self, doc: &DocumentMut) -> Result<KeyPath, String> {
        let path = self.controller_resolved(doc)?;
        resolve_ids(doc, &path)
    }

    fn controller_resolved(&self, doc: &DocumentMut) -> Result<KeyPath, String> {
        let Some((Seg::Key(first), rest)) = self.path.0.split_first() else {
            return Ok(self.path.clone());
        };
        if first != "controller" || doc.contains_key("controller") {
            return Ok(self.path.clone());
        }
        let tasks = doc.get("task").and_then(Item::as_array_of_tables);
        let with: Vec<usize> = tasks
            .map(|a| {
                a.iter()
                    .enumerate()
                    .filter(|(_, t)| t.contains_key("motion_compensation"))
                    .map(|(i, _)| i)
                    .collect()
            })
            .unwrap_or_default();
        match with.as_slice() {
            [i] => {
                let mut p = KeyPath::root().key("task").index(*i).key("motion_compensation");
                p.0.extend(rest.iter().cloned());
                Ok(p)
            }
            [] => Err("`controller.` names the [task.motion_compensation] table, and this scene has none".into()),
            _ => Err("`controller.` is ambiguous: several tasks have a [task.motion_compensation] table; write task[i].motion_compensation.…".into()),
        }
    }

    /// Parses `key.path=value`. The value is read as a TOML value (`3`, `2.5`, `true`,
    /// `[1, 2]`, `"text"`); anything that is not one is taken as a string.
    pub fn parse(flag: &str) -> Result<Self, OverrideError> {
        let err = |message: String| OverrideError {
            flag: flag.to_string(),
            message,
        };
        let (k, v) = flag
            .split_once('=')
            .ok_or_else(|| err("expected key.path=value".into()))?;
        let path = KeyPath::parse(k.trim()).map_err(err)?;
        let raw = v.trim();
        let value = raw.parse::<Value>().unwrap_or_else(|_| Value::from(raw));
        Ok(Self {
            flag: flag.to_string(),
            path,
            value,
        })
    }

    /// Writes the value into `doc`, returning the path written (`controller.…` resolved to
    /// its task). Missing tables on the way are created and the last key is created if its
    /// table lacks it (the schema then rejects unknown keys); array indices must exist.
    pub fn apply(&self, doc: &mut DocumentMut) -> Result<KeyPath, OverrideError> {
        let err = |message: String| OverrideError {
            flag: self.flag.clone(),
            message,
        };
        let path = self.resolved(doc).map_err(err)?;
        let Some((last, parents)) = path.0.split_last() else {
            return Err(err("the key path is empty".into()));
        };
        let mut node = NodeMut::Table(doc.as_table_mut());
        let mut walked = KeyPath::root();
        for seg in parents {
            walked = match seg {
                Seg::Key(k) => walked.key(k),
                Seg::Index(i) => walked.index(*i),
                // Resolved to indices above.
                Seg::Id(_) => return Err(err(format!("`{path}`: an id was not resolved"))),
            };
            node = node
                .child(seg)
                .ok_or_else(|| err(format!("`{walked}` does not exist in the scene")))?;
        }
        let value = self.value.clone();
        match (node, last) {
            (NodeMut::Table(t), Seg::Key(k)) | (NodeMut::Item(Item::Table(t)), Seg::Key(k)) => {
                t.insert(k, Item::Value(value));
            }
            (NodeMut::Item(Item::Value(Value::InlineTable(t))), Seg::Key(k))
            | (NodeMut::Value(Value::InlineTable(t)), Seg::Key(k)) => {
                t.insert(k, value);
            }
            (NodeMut::Item(Item::Value(Value::Array(a))), Seg::Index(i))
            | (NodeMut::Value(Value::Array(a)), Seg::Index(i)) => {
                if *i >= a.len() {
                    return Err(err(format!(
                        "`{walked}` has {} entries, index {i} is out of range",
                        a.len()
                    )));
                }
                a.replace(*i, value);
            }
            (NodeMut::Item(Item::ArrayOfTables(_)), Seg::Index(_)) => {
                return Err(err(format!(
                    "`{path}` is a table; set one of its keys instead"
                )));
            }
            _ => {
                return Err(err(format!(
                    "`{walked}` is not a table or array that `{path}` can be set in"
                )));
            }
        }
        Ok(path)
    }
}

/// `path` with each element named by id (`robot[linac]`) replaced by its index: the one
/// table of that array whose `id` is the name, or for an array without ids (`task`) whose
/// `device` is. The error names the ids there are.
fn resolve_ids(doc: &DocumentMut, path: &KeyPath) -> Result<KeyPath, String> {
    if !path.0.iter().any(|s| matches!(s, Seg::Id(_))) {
        return Ok(path.clone());
    }
    let mut out = KeyPath::root();
    // Past the end of the document the rest is kept as given: the writer creates missing
    // tables and reports missing indices.
    let mut node: Option<&Item> = Some(doc.as_item());
    for seg in &path.0 {
        let (resolved, here) = match seg {
            Seg::Key(k) => (seg.clone(), node.and_then(|it| it.get(k.as_str()))),
            Seg::Index(i) => (seg.clone(), node.and_then(|it| it.get(*i))),
            Seg::Id(name) => {
                let Some(it) = node else {
                    return Err(format!("`{out}` does not exist in the scene"));
                };
                let i = named_entry(it, name, &out)?;
                (Seg::Index(i), it.get(i))
            }
        };
        out.0.push(resolved);
        node = here;
    }
    Ok(out)
}

/// The index of the entry of the array `array` (at `at`) named `name`.
fn named_entry(array: &Item, name: &str, at: &KeyPath) -> Result<usize, String> {
    let n = match array {
        Item::ArrayOfTables(a) => a.len(),
        Item::Value(Value::Array(a)) => a.len(),
        _ => return Err(format!("`{at}` is not an array: `[{name}]` names nothing")),
    };
    let named = |key: &str| -> Vec<(usize, String)> {
        (0..n)
            .filter_map(|i| {
                let v = array.get(i)?.get(key)?.as_str()?;
                Some((i, v.to_string()))
            })
            .collect()
    };
    let ids = named("id");
    let by = if ids.is_empty() { named("device") } else { ids };
    let hits: Vec<usize> = by
        .iter()
        .filter(|(_, v)| v == name)
        .map(|(i, _)| *i)
        .collect();
    match hits.as_slice() {
        [i] => Ok(*i),
        [] => {
            let there: Vec<&str> = by.iter().map(|(_, v)| v.as_str()).collect();
            Err(format!(
                "`{at}` has no entry `{name}` (there are: {})",
                if there.is_empty() {
                    "none with an id".to_string()
                } else {
                    there.join(", ")
                }
            ))
        }
        _ => Err(format!(
            "`{at}[{name}]` is ambiguous: entries {} are all `{name}`; write an index",
            hits.iter()
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )),
    }
}

enum NodeMut<'a> {
    Table(&'a mut Table),
    Item(&'a mut Item),
    Value(&'a mut Value),
}

impl<'a> NodeMut<'a> {
    /// The child at `seg`. A missing key of a table is created as an empty inline table, so
    /// `--set robot[0].servo.bandwidth_hz=4` works on a robot written without `servo`; the
    /// schema then checks the keys (a mistyped one is an unknown key, with "did you mean").
    fn child(self, seg: &Seg) -> Option<NodeMut<'a>> {
        match (self, seg) {
            (NodeMut::Table(t), Seg::Key(k)) | (NodeMut::Item(Item::Table(t)), Seg::Key(k)) => {
                if !t.contains_key(k) {
                    t.insert(k, Item::Value(Value::InlineTable(Default::default())));
                }
                t.get_mut(k).map(NodeMut::Item)
            }
            (NodeMut::Item(Item::Value(Value::InlineTable(t))), Seg::Key(k))
            | (NodeMut::Value(Value::InlineTable(t)), Seg::Key(k)) => {
                if !t.contains_key(k) {
                    t.insert(k, Value::InlineTable(Default::default()));
                }
                t.get_mut(k).map(NodeMut::Value)
            }
            (NodeMut::Item(Item::ArrayOfTables(a)), Seg::Index(i)) => {
                a.get_mut(*i).map(NodeMut::Table)
            }
            (NodeMut::Item(Item::Value(Value::Array(a))), Seg::Index(i))
            | (NodeMut::Value(Value::Array(a)), Seg::Index(i)) => a.get_mut(*i).map(NodeMut::Value),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestResult = Result<(), Box<dyn std::error::Error>>;

    fn apply(text: &str, flag: &str) -> Result<String, Box<dyn std::error::Error>> {
        let mut doc: DocumentMut = text.parse()?;
        Override::parse(flag)?.apply(&mut doc)?;
        Ok(doc.to_string())
    }

    #[test]
    fn sets_values_in_tables_arrays_of_tables_inline_tables_and_arrays() -> TestResult {
        let text = "[scene]\nseed = 1\n\n[[robot]]\nid = \"a\"\nservo = { bandwidth_hz = 3 }\nq = [1, 2]\n";
        assert!(apply(text, "scene.seed=7")?.contains("seed = 7"));
        assert!(apply(text, "robot[0].servo.bandwidth_hz=12.5")?.contains("bandwidth_hz = 12.5"));
        let q: toml::Table = toml::from_str(&apply(text, "robot[0].q[1]=5")?)?;
        assert_eq!(q["robot"][0]["q"].as_array().map(|a| a.len()), Some(2));
        assert_eq!(q["robot"][0]["q"][1].as_integer(), Some(5));
        assert!(apply(text, "scene.name=Hello world")?.contains("name = \"Hello world\""));
        // Untouched lines keep their place.
        let out = apply(text, "scene.seed=7")?;
        assert_eq!(out.lines().nth(4), Some("id = \"a\""));
        Ok(())
    }

    #[test]
    fn entries_are_addressed_by_id_and_tasks_by_device() -> TestResult {
        let text = "[[robot]]\nid = \"elbow\"\n\n[[robot]]\nid = \"linac\"\nservo = { latency_ms = 2 }\n\n[[task]]\ndevice = \"linac\"\nrate_hz = 100\n";
        let t: toml::Table = toml::from_str(&apply(text, "robot[linac].servo.latency_ms=9")?)?;
        assert_eq!(t["robot"][1]["servo"]["latency_ms"].as_integer(), Some(9));
        assert!(t["robot"][0].get("servo").is_none());
        let t: toml::Table = toml::from_str(&apply(text, "task[linac].rate_hz=50")?)?;
        assert_eq!(t["task"][0]["rate_hz"].as_integer(), Some(50));
        let e = apply(text, "robot[kuka].servo.latency_ms=1")
            .err()
            .ok_or("accepted")?;
        assert!(
            e.to_string()
                .contains("no entry `kuka` (there are: elbow, linac)"),
            "{e}"
        );
        let two = format!("{text}\n[[task]]\ndevice = \"linac\"\n");
        let e = apply(&two, "task[linac].rate_hz=1")
            .err()
            .ok_or("accepted")?;
        assert!(e.to_string().contains("ambiguous"), "{e}");
        let e = apply(text, "scene[x].seed=1").err().ok_or("accepted")?;
        assert!(e.to_string().contains("does not exist"), "{e}");
        Ok(())
    }

    #[test]
    fn controller_names_the_one_motion_compensation_table() -> TestResult {
        let text = "[[task]]\ndevice = \"c\"\n\n[[task]]\ndevice = \"a\"\n\n[task.motion_compensation]\nprediction = { method = \"wlms\" }\n";
        let out = apply(text, "controller.prediction.method=none")?;
        let t: toml::Table = toml::from_str(&out)?;
        assert_eq!(
            t["task"][1]["motion_compensation"]["prediction"]["method"].as_str(),
            Some("none")
        );
        let e = apply("[scene]\nseed = 1\n", "controller.update=false")
            .err()
            .ok_or("accepted")?;
        assert!(e.to_string().contains("has none"), "{e}");
        Ok(())
    }

    #[test]
    fn missing_parents_and_bad_indices_name_the_flag() -> TestResult {
        let text = "[scene]\nseed = 1\n\n[[robot]]\nid = \"a\"\nq = [1, 2]\n";
        let mut doc: DocumentMut = text.parse()?;
        let e = Override::parse("robot[3].id=x")?
            .apply(&mut doc)
            .err()
            .ok_or("accepted robot[3]")?;
        assert_eq!(e.flag, "robot[3].id=x");
        assert!(e.message.contains("`robot[3]` does not exist"), "{e}");
        let e = Override::parse("robot[0].q[9]=1")?
            .apply(&mut doc)
            .err()
            .ok_or("accepted q[9]")?;
        assert!(e.message.contains("out of range"), "{e}");
        assert!(Override::parse("scene.seed").is_err());
        // A table the file leaves out is created on the way (the schema checks its keys).
        let t: toml::Table = toml::from_str(&apply(text, "robot[0].servo.bandwidth_hz=4")?)?;
        assert_eq!(t["robot"][0]["servo"]["bandwidth_hz"].as_integer(), Some(4));
        Ok(())
    }
}
