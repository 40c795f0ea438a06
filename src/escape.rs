//! Escaping at the edge: a user string (a file name, an experiment's name, a `[sources]` note,
//! bytes of an input quoted in an error) rendered into Markdown, HTML or a terminal so that it
//! stays text, and numbers written with a bounded width. Every writer of summary.md, the pages
//! and the messages goes through these.

/// A user string as Markdown text: line breaks and other control characters become spaces,
/// the characters that open HTML become entities, and the punctuation that starts Markdown
/// syntax (pipes that end a table cell, links, emphasis, code) is backslash-escaped, so the
/// string can neither end a table row, forge a row, nor open a tag or a link.
pub fn markdown(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '|' | '\\' | '`' | '*' | '_' | '[' | ']' | '(' | ')' | '#' | '!' | '~' => {
                out.push('\\');
                out.push(ch);
            }
            c if c.is_control() || is_bidi(c) => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// A user string as HTML text (element content or a quoted attribute value).
pub fn html(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Unicode's bidirectional overrides and isolates, which reorder what a terminal or a page
/// shows (a name that reads as another).
fn is_bidi(c: char) -> bool {
    matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}' | '\u{200e}' | '\u{200f}')
}

fn push_escaped(out: &mut String, c: char) {
    match c {
        '\n' => out.push_str("\\n"),
        '\r' => out.push_str("\\r"),
        '\t' => out.push_str("\\t"),
        c => out.push_str(&format!("\\u{{{:x}}}", c as u32)),
    }
}

/// A user string for a terminal on one line: every control character (escape sequences, line
/// breaks, backspace) and bidirectional override is shown escaped (`\u{1b}`, `\n`), so quoted
/// input cannot move the cursor, recolour the terminal or forge a line.
pub fn terminal(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if c.is_control() || is_bidi(c) {
            push_escaped(&mut out, c);
        } else {
            out.push(c);
        }
    }
    out
}

/// A message of several lines for a terminal: as [`terminal`], but its line breaks (and tabs)
/// kept.
pub fn terminal_lines(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if (c.is_control() && c != '\n' && c != '\t') || is_bidi(c) {
            push_escaped(&mut out, c);
        } else {
            out.push(c);
        }
    }
    out
}

/// A number of at most 14 characters: plain with up to 6 decimals between 10⁻³ and 10⁶ in
/// magnitude, in scientific form beyond (`1.000000e300`, not 300 digits), and
/// `NaN`, `inf`, `-inf` as such.
pub fn number(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if a == 0.0 || (1e-3..1e6).contains(&a) {
        let s = format!("{x:.6}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.into()
        }
    } else {
        format!("{x:.6e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_neutralises_rows_tags_and_links() {
        let s = "a|b\n| forged | row |\n<img src=x>[link](javascript:x)";
        let m = markdown(s);
        assert!(!m.contains('\n') && !m.contains('<'), "{m}");
        assert!(m.split("\\|").all(|p| !p.contains('|')), "{m}");
        assert!(m.contains("\\[link\\]\\(javascript:x\\)"), "{m}");
        assert_eq!(markdown("plain name-1.2"), "plain name-1.2");
    }

    #[test]
    fn html_escapes_the_five_characters() {
        assert_eq!(
            html("<a href=\"x\">'&'</a>"),
            "&lt;a href=&quot;x&quot;&gt;&#39;&amp;&#39;&lt;/a&gt;"
        );
    }

    #[test]
    fn terminal_shows_control_characters_escaped() {
        assert_eq!(terminal("a\u{1b}[31mred\nx"), "a\\u{1b}[31mred\\nx");
        assert_eq!(
            terminal_lines("a\u{1b}]0;t\u{7}\nb\u{202e}c"),
            "a\\u{1b}]0;t\\u{7}\nb\\u{202e}c"
        );
        assert_eq!(terminal("é ok"), "é ok");
    }

    #[test]
    fn numbers_have_a_bounded_width() {
        for x in [
            1e300,
            -1e300,
            -1e-300,
            -999999.9999,
            123456789.123,
            0.1,
            -0.0,
            5.0,
            f64::NAN,
            1e9,
            0.000999,
        ] {
            let s = number(x);
            assert!(s.len() <= 14, "{x}: {s}");
            if x.is_finite() {
                let back: f64 = s.parse().unwrap();
                assert!((back - x).abs() <= 1e-6 * x.abs().max(1e-3), "{x}: {s}");
            }
        }
        assert_eq!(number(1e300), "1.000000e300");
        assert_eq!(number(0.5), "0.5");
        assert_eq!(number(20.0), "20");
    }
}
