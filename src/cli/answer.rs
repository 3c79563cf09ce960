//! How a command answers: JSON or text on stdout, messages on stderr escaped for the
//! terminal, and the exit codes of the README (0 done, 1 a gate or an expectation failed,
//! 2 bad input with nothing run).

use std::io::Write as _;
use std::process::ExitCode;

/// Writes to stdout. A closed pipe (`medrob … | head -1`) is not an error: the reader has
/// what it wanted, so the rest is dropped quietly (println! would panic).
pub fn say(text: &str) {
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|_| out.flush());
}

/// Writes a line to stderr, with every line escaped for the terminal; never panics.
pub fn say_err(text: &str) {
    let _ = writeln!(
        std::io::stderr().lock(),
        "{}",
        crate::text::escape_lines(text)
    );
}

/// Bad input: the message on stderr, exit 2.
pub fn bad_input(msg: impl std::fmt::Display) -> ExitCode {
    say_err(&format!("error: {msg}"));
    ExitCode::from(2)
}

/// `v` as pretty JSON with a final newline.
pub fn json_text(v: &impl serde::Serialize) -> String {
    serde_json::to_string_pretty(v).unwrap_or_default() + "\n"
}

/// A JSON answer: printed with exit 0, or bad input.
pub fn json_answer<T: serde::Serialize>(answer: Result<T, String>) -> ExitCode {
    match answer {
        Ok(j) => {
            say(&json_text(&j));
            ExitCode::SUCCESS
        }
        Err(e) => bad_input(e),
    }
}

/// A JSON answer with a gate: printed, then exit 0 when it passed, 1 saying `failed`
/// otherwise; bad input is exit 2.
pub fn gated_answer(answer: Result<(serde_json::Value, bool), String>, failed: &str) -> ExitCode {
    match answer {
        Ok((j, passed)) => {
            say(&json_text(&j));
            if passed {
                ExitCode::SUCCESS
            } else {
                say_err(failed);
                ExitCode::from(1)
            }
        }
        Err(e) => bad_input(e),
    }
}
