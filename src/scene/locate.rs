//! Finds where a key path sits in the scene text, for line/column in messages.

use toml_edit::{Document, Item, Table, Value};

use crate::scene::keypath::{KeyPath, Seg};

/// 1-based line and column of a byte offset in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(offset, |i| offset - i - 1) + 1;
    (line, col)
}

/// The parsed text with spans, to look key paths up in.
pub struct Locator {
    doc: Option<Document<String>>,
}

#[derive(Clone, Copy)]
enum Node<'a> {
    Table(&'a Table),
    Item(&'a Item),
    Value(&'a Value),
}

impl<'a> Node<'a> {
    fn child(&self, seg: &Seg, best: &mut Option<usize>) -> Option<Node<'a>> {
        match (*self, seg) {
            (Node::Table(t), Seg::Key(k)) | (Node::Item(Item::Table(t)), Seg::Key(k)) => {
                let (key, it) = t.get_key_value(k)?;
                *best = key.span().map(|s| s.start).or(*best);
                Some(Node::Item(it))
            }
            (Node::Item(Item::Value(Value::InlineTable(t))), Seg::Key(k))
            | (Node::Value(Value::InlineTable(t)), Seg::Key(k)) => {
                let (key, it) = t.get_key_value(k)?;
                *best = key.span().map(|s| s.start).or(*best);
                Some(Node::Item(it))
            }
            (Node::Item(Item::ArrayOfTables(a)), Seg::Index(i)) => {
                let t = a.get(*i)?;
                *best = t.span().map(|s| s.start).or(*best);
                Some(Node::Table(t))
            }
            (Node::Item(Item::Value(Value::Array(a))), Seg::Index(i))
            | (Node::Value(Value::Array(a)), Seg::Index(i)) => {
                let v = a.get(*i)?;
                *best = v.span().map(|s| s.start).or(*best);
                Some(Node::Value(v))
            }
            _ => None,
        }
    }
}

impl Locator {
    /// Parses `text` (a document that does not parse gives no positions).
    pub fn new(text: &str) -> Self {
        Self {
            doc: Document::parse(text.to_string()).ok(),
        }
    }

    /// Line and column of the deepest part of `path` present in the document: the key when
    /// there is one, else the value.
    pub fn find(&self, path: &KeyPath) -> Option<(usize, usize)> {
        let doc = self.doc.as_ref()?;
        let mut node = Node::Table(doc.as_table());
        let mut best: Option<usize> = None;
        for seg in &path.0 {
            match node.child(seg, &mut best) {
                Some(n) => node = n,
                None => break,
            }
        }
        best.map(|o| line_col(doc.raw(), o))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_keys_in_tables_arrays_of_tables_and_inline_tables() -> Result<(), String> {
        let text = "[scene]\nname = \"x\"\n\n[[robot]]\nid = \"a\"\n\n[[robot]]\nid = \"b\"\nservo = { bandwidth_hz = 3 }\nq = [1, 2, 3]\n";
        let loc = Locator::new(text);
        let at = |p: &str| -> Result<Option<(usize, usize)>, String> {
            Ok(loc.find(&KeyPath::parse(p)?))
        };
        assert_eq!(at("scene.name")?, Some((2, 1)));
        assert_eq!(at("robot[1].id")?, Some((8, 1)));
        assert_eq!(at("robot[1].servo.bandwidth_hz")?, Some((9, 11)));
        assert_eq!(at("robot[1].q[2]")?, Some((10, 12)));
        // A missing key falls back to the deepest part found.
        assert_eq!(at("robot[1].servo.nope")?, Some((9, 1)));
        Ok(())
    }
}
