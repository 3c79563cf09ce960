//! Text from users (ids, keys, paths, values) as messages show it on a terminal.

use std::borrow::Cow;

/// `s` with every character that could rewrite a terminal line escaped as `\u{…}`: control
/// characters (carriage return, escape, newline, tab), the bidirectional overrides and
/// isolates (U+202A–U+202E, U+2066–U+2069) and the other invisible format characters. A
/// message quoting an id like `"a\rok"` or `"\u{202e}evil"` can then not spoof its line.
pub fn escape(s: &str) -> Cow<'_, str> {
    if !s.chars().any(needs_escape) {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if needs_escape(c) {
            out.push_str(&format!("\\u{{{:x}}}", c as u32));
        } else {
            out.push(c);
        }
    }
    Cow::Owned(out)
}

fn needs_escape(c: char) -> bool {
    c.is_control()
        || matches!(c,
            '\u{200b}'..='\u{200f}'
            | '\u{2028}'..='\u{202e}'
            | '\u{2060}'..='\u{206f}'
            | '\u{feff}'
            | '\u{fff9}'..='\u{fffb}'
            | '\u{061c}'
            | '\u{00ad}')
}

/// The most characters of one user-supplied value a message echoes.
pub const ECHO_CHARS: usize = 200;

/// [`escape`]d, and cut to `max` characters with its length said (`abc… (102400
/// characters)`): a 100-kB id echoed in every message it appears in would fill a terminal.
pub fn escape_within(s: &str, max: usize) -> String {
    let n = s.chars().count();
    if n <= max {
        return escape(s).into_owned();
    }
    let head: String = s.chars().take(max.saturating_sub(40).max(8)).collect();
    format!("{}… ({n} characters)", escape(&head))
}

/// [`escape_within`] at [`ECHO_CHARS`].
pub fn escape_capped(s: &str) -> String {
    escape_within(s, ECHO_CHARS)
}

/// Each line of a multi-line message escaped on its own: the line breaks medrob puts
/// between problems stay, anything inside a line is shown escaped.
pub fn escape_lines(s: &str) -> String {
    s.split('\n')
        .map(|l| escape(l).into_owned())
        .collect::<Vec<_>>()
        .join("\n")
}

/// Names as a message lists them: `` `a`, `b`, `c` ``.
pub fn backticked(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The closest of `known` to `word` within an edit distance of 2 (or a third of its
/// length), for "did you mean" hints.
pub fn closest<'a>(word: &str, known: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let limit = 2.max(word.chars().count() / 3);
    known
        .into_iter()
        .map(|k| (edit_distance(word, k), k))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, k)| k)
}

/// Levenshtein distance (with adjacent transpositions counted as one edit).
pub fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev2 = vec![0usize; b.len() + 1];
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for i in 1..=a.len() {
        let mut cur = vec![i; b.len() + 1];
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            cur[j] = (prev[j] + 1).min(cur[j - 1] + 1).min(prev[j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                cur[j] = cur[j].min(prev2[j - 2] + 1);
            }
        }
        prev2 = std::mem::replace(&mut prev, cur);
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_and_bidi_characters_are_escaped() {
        assert_eq!(escape("arm_1"), "arm_1");
        assert_eq!(escape("a\rb"), "a\\u{d}b");
        assert_eq!(escape("\u{202e}lbr"), "\\u{202e}lbr");
        assert_eq!(escape("x\u{1b}[2J"), "x\\u{1b}[2J");
        assert_eq!(escape_lines("one\ntwo\r"), "one\ntwo\\u{d}");
    }

    #[test]
    fn did_you_mean() {
        assert_eq!(closest("kiand", ["kind", "id", "shape"]), Some("kind"));
        assert_eq!(
            closest("raduis_m", ["radius_m", "size_m"]),
            Some("radius_m")
        );
        assert_eq!(closest("zzzz", ["kind", "id"]), None);
        assert_eq!(edit_distance("ab", "ba"), 1);
    }
}
