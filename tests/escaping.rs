//! Text that reaches a table, a page or a terminal is escaped at the edge (issue 28): user
//! strings with line breaks, pipes and HTML cannot forge rows of summary.md or tags of the page,
//! and bytes of an input quoted in an error cannot drive the terminal.

use std::path::Path;

mod common;
use common::mpcrl;

/// The tiny experiment named NAME with the source note NOTE of its gamma.
fn tiny() -> String {
    common::experiment(&[("name", "\"NAME\"")], "[sources]\ngamma = \"NOTE\"\n")
}

/// The forged row, tag and link the strings carry.
const FORGED_ROW: &str = "| forged | row |";

#[test]
fn a_name_and_a_note_with_line_breaks_pipes_and_html_stay_text_in_the_summary_and_the_page() {
    let d = tempfile::tempdir().unwrap();
    // TOML basic strings: \n is a line break
    let name = r#"x\n| forged | row |\n<img src=x onerror=alert(1)>"#;
    let note =
        r#"chosen: a | b\n| forged | row |\n<script>alert(2)</script>[l](javascript:alert(3))"#;
    let text = tiny().replace("NAME", name).replace("NOTE", note);
    let cfg = d.path().join("e.toml");
    std::fs::write(&cfg, text).unwrap();
    let out = d.path().join("out");
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    if !o.status.success() {
        // a name the experiment refuses cannot forge anything; the note alone must still be
        // escaped, so the run is repeated with a plain name
        assert_eq!(o.status.code(), Some(1), "{err}");
        let text = tiny().replace("NAME", "plain").replace("NOTE", note);
        std::fs::write(&cfg, text).unwrap();
        let o = mpcrl(&[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.lines().all(|l| !l.trim_start().starts_with(FORGED_ROW)),
        "a forged row in summary.md:\n{md}"
    );
    assert!(
        !md.contains("<img") && !md.contains("<script"),
        "raw HTML in summary.md"
    );
    assert!(!md.contains("](javascript:"), "a live link in summary.md");
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(!page.contains("<img src=x") && !page.contains("<script>alert"));
    assert!(
        !page.contains("href=\"javascript:"),
        "a javascript link on the page"
    );
    assert!(
        !page.contains("<td>forged</td>"),
        "a forged table row on the page"
    );
}

#[test]
fn input_bytes_in_an_error_are_shown_escaped_not_sent_to_the_terminal() {
    let d = tempfile::tempdir().unwrap();
    // a recording whose bad cell holds an escape sequence that would clear the screen
    let csv = d.path().join("bad.csv");
    std::fs::write(
        &csv,
        "t,x,y,yaw\n0,0,0,0\n0.1,\u{1b}[2J\u{1b}]0;owned\u{7},0,0\n",
    )
    .unwrap();
    let o = mpcrl(&["dataset", "inspect", csv.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        !err.contains('\u{1b}') && !err.contains('\u{7}'),
        "raw control bytes in: {err:?}"
    );
    // a file name with a line break and an escape sequence, named in the error
    let odd = d.path().join("a\nerror: forged\u{1b}[31m.toml");
    let o = mpcrl(&["run", "--config", odd.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(!err.contains('\u{1b}'), "{err:?}");
    assert_eq!(
        err.lines().filter(|l| l.starts_with("error:")).count(),
        1,
        "a forged error line: {err:?}"
    );
    assert!(Path::new(&odd).parent().is_some());
}
