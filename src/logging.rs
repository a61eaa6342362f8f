//! The log: `tracing` to standard error (journald under systemd), one line per event, and
//! nothing a logged value holds can forge another line. Values come from outside (a model path
//! in a `set`, a camera URI, a label name, a configuration file): a newline in one, which TOML
//! writes as `\n`, would otherwise end the line and begin a forged `ERROR` of the attacker's
//! wording, and a raw control character could rewrite a terminal. Every control character
//! (and the Unicode line separators and direction overrides) of every field and message is
//! written escaped, `\n`, `\u{1}`.

use std::borrow::Cow;
use std::fmt::Write as _;
use tracing_subscriber::field::MakeExt;

/// Characters that must not reach the log raw: C0 and C1 controls, DEL, the line and
/// paragraph separators, and the bidirectional overrides and isolates.
fn unsafe_char(c: char) -> bool {
    c.is_control()
        || matches!(
            c,
            '\u{2028}' | '\u{2029}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}'
        )
}

/// `s` with every character that could forge a line or rewrite a terminal escaped (`\n`,
/// `\r`, `\t`, `\u{1b}`); `s` itself when it holds none.
pub fn escape_controls(s: &str) -> Cow<'_, str> {
    if !s.chars().any(unsafe_char) {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if !unsafe_char(c) {
            out.push(c);
            continue;
        }
        match c {
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c => {
                let _ = write!(out, "\\u{{{:x}}}", c as u32);
            }
        }
    }
    Cow::Owned(out)
}

/// Set up the log: `filter` (tracing's `EnvFilter` syntax; `info` when it does not parse),
/// standard error, colours only on a terminal, every value escaped.
pub fn init(filter: &str) {
    let fields = tracing_subscriber::fmt::format::debug_fn(|w, field, value| {
        let mut text = String::new();
        let _ = write!(text, "{value:?}");
        let text = escape_controls(&text);
        if field.name() == "message" {
            w.write_str(&text)
        } else {
            write!(w, "{}={text}", field.name())
        }
    })
    .delimited(" ");
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_new(filter).unwrap_or_else(|_| "info".into()),
        )
        .fmt_fields(fields)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_escaped_and_plain_text_kept() {
        assert!(matches!(
            escape_controls("model /m/a b.json"),
            Cow::Borrowed(_)
        ));
        assert_eq!(
            escape_controls("/tmp/x\nERROR xtiond: forged\r\x01\x1b[2J\u{7f}"),
            "/tmp/x\\nERROR xtiond: forged\\r\\u{1}\\u{1b}[2J\\u{7f}"
        );
        assert_eq!(
            escape_controls("é\u{2028}\u{202e}x"),
            "é\\u{2028}\\u{202e}x"
        );
        assert_eq!(escape_controls("tab\there"), "tab\\there");
    }
}
