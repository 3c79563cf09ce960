//! The layers of shared/design.md §2, checked on the source: the algorithm modules use
//! nalgebra (and small numeric crates) only, and controllers never reach into the world.

use std::path::{Path, PathBuf};

use crate::common::root;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Lines of the files of `modules` (folders or `name.rs` under src/) that name one of
/// `forbidden`, comments left out.
fn offending(modules: &[&str], forbidden: &[&str]) -> Vec<String> {
    let src = root().join("src");
    let mut files = Vec::new();
    for m in modules {
        rust_files(&src.join(m), &mut files);
        let single = src.join(format!("{m}.rs"));
        if single.is_file() {
            files.push(single);
        }
    }
    let mut hits = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap_or_default();
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            for word in forbidden {
                if code.contains(word) {
                    hits.push(format!("{}:{}: {}", f.display(), i + 1, line.trim()));
                }
            }
        }
    }
    hits
}

#[test]
fn algorithm_modules_import_neither_the_simulation_nor_rapier_nor_rerun() {
    let algorithms = [
        "math",
        "kinematics",
        "imaging",
        "registration",
        "motion",
        "planning",
    ];
    let forbidden = [
        "rapier3d",
        "rerun",
        "crate::sim",
        "crate::record",
        "crate::run",
        "crate::scene",
        "crate::control",
        "crate::output",
        "crate::model",
        "crate::engine",
        "crate::sensors",
        "crate::events",
        "crate::ids",
    ];
    let hits = offending(&algorithms, &forbidden);
    assert!(
        hits.is_empty(),
        "algorithm modules reach up a layer:\n{}",
        hits.join("\n")
    );
}

#[test]
fn controllers_read_only_their_inbox() {
    let hits = offending(
        &["control", "navigation"],
        &[
            "rapier3d",
            "rerun",
            "crate::sim",
            "crate::run",
            "crate::engine",
            "Observation",
            "RoomView",
            "crate::output",
        ],
    );
    assert!(
        hits.is_empty(),
        "a controller reads the simulation:\n{}",
        hits.join("\n")
    );
}

/// The order below the model (design.md §2.1): the room's static parts and its view at the
/// bottom, the families (motion sources, sensors, control) on it, each reading the room and
/// the contracts, never the model that aggregates them nor the engine that runs them.
#[test]
fn the_room_and_the_families_sit_below_the_model_and_the_engine() {
    let above = [
        "crate::model",
        "crate::engine",
        "crate::output",
        "crate::scene",
        "crate::run",
        "crate::cli",
    ];
    let mut hits = Vec::new();
    for (modules, also) in [
        (&["room"][..], &["crate::sensors", "crate::control"][..]),
        (&["sources"][..], &["crate::sensors", "crate::control"][..]),
        (&["sensors"][..], &["crate::control", "Observation"][..]),
        (&["control"][..], &[][..]),
        (&["navigation"][..], &[][..]),
    ] {
        let forbidden: Vec<&str> = above.iter().chain(also).copied().collect();
        hits.extend(offending(modules, &forbidden));
    }
    assert!(
        hits.is_empty(),
        "a lower layer reaches up:\n{}",
        hits.join("\n")
    );
}

/// Ground truth belongs to the probes (and the recorder): a measurement, a controller or a
/// motion algorithm that read the breathing driver's state (its inhale flag, its signal) or
/// a `*_true` quantity would make every figure built on it optimistic. Sensors sample the
/// room as it is (a structure's pose, through the view); what drives it stays hidden.
#[test]
fn no_measurement_controller_or_motion_algorithm_reads_ground_truth() {
    let hits = offending(
        &["sensors", "control", "navigation", "motion"],
        &[".driver.", "_true", "inhaling("],
    );
    // The generator G is the driver: its own module defines it.
    let hits: Vec<String> = hits
        .into_iter()
        .filter(|h| !h.contains("src/motion/breathing.rs"))
        .collect();
    assert!(
        hits.is_empty(),
        "ground truth read outside the probes:\n{}",
        hits.join("\n")
    );
}

/// The module path of a source file (`src/control/stack.rs` → `control::stack`;
/// `mod.rs` names its folder; `lib.rs` and `main.rs` the crate root).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    if parts == ["lib"] || parts == ["main"] {
        parts.clear();
    }
    parts
}

/// The text without `#[cfg(test)] mod … { … }` blocks and `//` comments (test code may
/// import freely; a doc link is not an import).
fn without_tests_and_comments(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let after = &rest[at..];
        match after.find('{') {
            Some(open) if after[..open].contains("mod ") => {
                let mut depth = 0;
                let mut end = after.len();
                for (k, ch) in after[open..].char_indices() {
                    match ch {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                end = open + k + 1;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                rest = &after[end..];
            }
            _ => {
                out.push_str("#[cfg(test)]");
                rest = &after["#[cfg(test)]".len()..];
            }
        }
    }
    out.push_str(rest);
    out.lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The import circles between files of the crate: every `crate::…` and `super::…` path
/// (one level of `{…}` groups expanded) resolved to the deepest module file it names, and
/// the strongly connected groups of more than one file (what `shared/tools/cycles.py`
/// reports).
fn import_circles() -> Vec<Vec<String>> {
    use std::collections::BTreeMap;
    let src = root().join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let modules: BTreeMap<Vec<String>, String> = files
        .iter()
        .map(|f| {
            (
                module_of(&src, f),
                f.strip_prefix(&src).unwrap().display().to_string(),
            )
        })
        .collect();
    let resolve = |path: &[String]| -> Option<&String> {
        (0..=path.len()).rev().find_map(|k| modules.get(&path[..k]))
    };
    let word = |c: char| c.is_alphanumeric() || c == '_';
    let mut edges: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for f in &files {
        let me = module_of(&src, f);
        let name = f.strip_prefix(&src).unwrap().display().to_string();
        let text = without_tests_and_comments(&std::fs::read_to_string(f).unwrap());
        let mut targets = Vec::new();
        for head in ["crate::", "super::"] {
            let mut from = 0;
            while let Some(k) = text[from..].find(head) {
                let at = from + k;
                from = at + head.len();
                if at > 0 && text[..at].chars().next_back().is_some_and(word) {
                    continue;
                }
                // The path's segments, then an optional `{…}` group.
                let tail = &text[from..];
                let mut segs: Vec<String> = Vec::new();
                let mut rest = tail;
                loop {
                    let n = rest.find(|c: char| !word(c)).unwrap_or(rest.len());
                    if n == 0 {
                        break;
                    }
                    segs.push(rest[..n].to_string());
                    rest = &rest[n..];
                    match rest.strip_prefix("::") {
                        Some(r) => rest = r,
                        None => break,
                    }
                }
                let base: Vec<String> = if head == "crate::" {
                    segs.clone()
                } else {
                    let mut b: Vec<String> = me[..me.len().saturating_sub(1)].to_vec();
                    b.extend(segs.clone());
                    b
                };
                let mut heads = vec![base.clone()];
                if let Some(group) = rest.strip_prefix('{') {
                    let inner = &group[..group.find('}').unwrap_or(group.len())];
                    let items: Vec<Vec<String>> = inner
                        .split(',')
                        .map(|x| x.trim().split("::").next().unwrap_or("").trim().to_string())
                        .filter(|x| !x.is_empty() && x != "self")
                        .map(|x| {
                            let mut h = base.clone();
                            h.push(x);
                            h
                        })
                        .collect();
                    if !items.is_empty() {
                        heads = items;
                    }
                }
                for h in heads {
                    if let Some(t) = resolve(&h)
                        && *t != name
                    {
                        targets.push(t.clone());
                    }
                }
            }
        }
        targets.sort();
        targets.dedup();
        edges.insert(name, targets);
    }
    // Strongly connected groups (Tarjan).
    struct Tarjan<'a> {
        edges: &'a BTreeMap<String, Vec<String>>,
        index: BTreeMap<String, usize>,
        low: BTreeMap<String, usize>,
        stack: Vec<String>,
        on: std::collections::BTreeSet<String>,
        next: usize,
        out: Vec<Vec<String>>,
    }
    impl Tarjan<'_> {
        fn visit(&mut self, v: &str) {
            self.index.insert(v.to_string(), self.next);
            self.low.insert(v.to_string(), self.next);
            self.next += 1;
            self.stack.push(v.to_string());
            self.on.insert(v.to_string());
            for w in self.edges.get(v).cloned().unwrap_or_default() {
                if !self.index.contains_key(&w) {
                    self.visit(&w);
                    let l = self.low[&w].min(self.low[v]);
                    self.low.insert(v.to_string(), l);
                } else if self.on.contains(&w) {
                    let l = self.index[&w].min(self.low[v]);
                    self.low.insert(v.to_string(), l);
                }
            }
            if self.low[v] == self.index[v] {
                let mut group = Vec::new();
                while let Some(w) = self.stack.pop() {
                    self.on.remove(&w);
                    let done = w == v;
                    group.push(w);
                    if done {
                        break;
                    }
                }
                if group.len() > 1 {
                    group.sort();
                    self.out.push(group);
                }
            }
        }
    }
    let mut t = Tarjan {
        edges: &edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: Default::default(),
        next: 0,
        out: Vec::new(),
    };
    for v in edges.keys() {
        if !t.index.contains_key(v) {
            t.visit(v);
        }
    }
    t.out
}

/// No import circle between files, but the one engine circle issue 18 still has to cut
/// (sensors read the engine's view, the model holds the control kinds): a ratchet until then —
/// no new circle, and that one may only shrink.
/// The tree's files import each other without a circle (design.md §2: the room and the
/// contracts below the families, the families below the model, the model below the engine,
/// the engine below the outputs), so that any file can be read, tested and changed with
/// what lies under it alone.
#[test]
fn no_import_circle_between_files() {
    let circles = import_circles();
    assert!(
        circles.is_empty(),
        "import circles:\n{}",
        circles
            .iter()
            .map(|c| c.join(" "))
            .collect::<Vec<_>>()
            .join("\n")
    );
}
