//! Key paths into a scene document, written `robot[0].servo.bandwidth_hz`.

use std::fmt;

/// One step of a [`KeyPath`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Seg {
    /// A table key.
    Key(String),
    /// An array index.
    Index(usize),
    /// An element of an array of tables named by its `id` (a task by its `device`):
    /// `robot[linac]`. `--set` resolves it to an index before writing.
    Id(String),
}

/// A path to a value in a TOML document.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct KeyPath(pub Vec<Seg>);

impl KeyPath {
    /// The empty path (the document itself).
    pub fn root() -> Self {
        Self(Vec::new())
    }

    /// This path extended by a key.
    pub fn key(&self, k: &str) -> Self {
        let mut v = self.0.clone();
        v.push(Seg::Key(k.to_string()));
        Self(v)
    }

    /// This path extended by an index.
    pub fn index(&self, i: usize) -> Self {
        let mut v = self.0.clone();
        v.push(Seg::Index(i));
        Self(v)
    }

    /// Whether `prefix` is this path or one of its ancestors.
    pub fn starts_with(&self, prefix: &KeyPath) -> bool {
        self.0.starts_with(&prefix.0)
    }

    /// Parses `a.b[2].c` (also accepting `a.b.2.c`), and `robot[linac].c` (an element named
    /// by its id). Keys and ids are bare TOML keys.
    pub fn parse(s: &str) -> Result<Self, String> {
        let mut segs = Vec::new();
        if s.trim().is_empty() {
            return Err("the key path is empty".into());
        }
        for part in s.split('.') {
            let (name, mut rest) = match part.find('[') {
                Some(i) => (&part[..i], &part[i..]),
                None => (part, ""),
            };
            if name.is_empty() && rest.is_empty() {
                return Err(format!("`{s}` has an empty key"));
            }
            if !name.is_empty() {
                if let Ok(i) = name.parse::<usize>() {
                    segs.push(Seg::Index(i));
                } else if is_bare_key(name) {
                    segs.push(Seg::Key(name.to_string()));
                } else {
                    return Err(format!("`{name}` in `{s}` is not a bare key"));
                }
            }
            while !rest.is_empty() {
                let close = rest
                    .find(']')
                    .ok_or_else(|| format!("`{s}` has an unclosed `[`"))?;
                let inner = &rest[1..close];
                if let Ok(idx) = inner.parse::<usize>() {
                    segs.push(Seg::Index(idx));
                } else if is_bare_key(inner) {
                    segs.push(Seg::Id(inner.to_string()));
                } else {
                    return Err(format!("`{inner}` in `{s}` is not an array index or an id"));
                }
                rest = &rest[close + 1..];
                if !rest.is_empty() && !rest.starts_with('[') {
                    return Err(format!("`{s}` has text after `]`"));
                }
            }
        }
        Ok(Self(segs))
    }

    /// From the path serde_ignored reports for an unknown key.
    pub fn from_ignored(p: &serde_ignored::Path<'_>) -> Self {
        fn walk(p: &serde_ignored::Path<'_>, out: &mut Vec<Seg>) {
            match p {
                serde_ignored::Path::Root => {}
                serde_ignored::Path::Seq { parent, index } => {
                    walk(parent, out);
                    out.push(Seg::Index(*index));
                }
                serde_ignored::Path::Map { parent, key } => {
                    walk(parent, out);
                    out.push(Seg::Key(key.to_string()));
                }
                serde_ignored::Path::Some { parent }
                | serde_ignored::Path::NewtypeStruct { parent }
                | serde_ignored::Path::NewtypeVariant { parent } => walk(parent, out),
            }
        }
        let mut v = Vec::new();
        walk(p, &mut v);
        Self(v)
    }

    /// From the path serde_path_to_error reports for a type error.
    pub fn from_serde_path(p: &serde_path_to_error::Path) -> Self {
        let mut v = Vec::new();
        for s in p.iter() {
            match s {
                serde_path_to_error::Segment::Seq { index } => v.push(Seg::Index(*index)),
                serde_path_to_error::Segment::Map { key } => v.push(Seg::Key(key.clone())),
                serde_path_to_error::Segment::Enum { variant } => v.push(Seg::Key(variant.clone())),
                serde_path_to_error::Segment::Unknown => {}
            }
        }
        Self(v)
    }
}

/// Whether `s` is a bare TOML key (letters, digits, `_`, `-`).
fn is_bare_key(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

impl fmt::Display for KeyPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            return f.write_str("(document)");
        }
        for (i, s) in self.0.iter().enumerate() {
            match s {
                Seg::Key(k) if i == 0 => write!(f, "{k}")?,
                Seg::Key(k) => write!(f, ".{k}")?,
                Seg::Index(n) => write!(f, "[{n}]")?,
                Seg::Id(id) => write!(f, "[{id}]")?,
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_display_round_trip() -> Result<(), String> {
        for s in [
            "scene.seed",
            "robot[0].servo.bandwidth_hz",
            "task[1].waypoints[2].q_deg[3]",
        ] {
            assert_eq!(KeyPath::parse(s)?.to_string(), s);
        }
        assert_eq!(KeyPath::parse("robot.0.id")?.to_string(), "robot[0].id");
        assert_eq!(
            KeyPath::parse("robot[linac].servo")?.0[1],
            Seg::Id("linac".into())
        );
        assert_eq!(
            KeyPath::parse("robot[linac].servo")?.to_string(),
            "robot[linac].servo"
        );
        assert!(KeyPath::parse("robot[x y]").is_err());
        assert!(KeyPath::parse("robot[]").is_err());
        assert!(KeyPath::parse("a..b").is_err());
        assert!(KeyPath::parse("").is_err());
        Ok(())
    }
}
