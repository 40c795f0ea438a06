//! `report.html`: one self-contained page per output folder (`mpcrl run`, `bench`, `tune`),
//! opened from disk with no network. It holds the command's Markdown summary rendered to HTML
//! (its tables: groups with verified success rates, replay, the paper's finding, bench targets),
//! every figure inline as SVG, the environment, the inputs' sha256 digests and the timing note.
//!
//! Tables sort by a click on a column head through a few lines of inline script; with scripts
//! off the page reads the same, unsorted. Nothing is fetched: no external style, script, font
//! or image.

use std::path::{Path, PathBuf};

use crate::environment::{Environment, FileDigest, Provenance};

/// What a page shows.
#[derive(Clone, Debug)]
pub struct Page<'a> {
    /// The page title (the report's name and the command).
    pub title: String,
    /// The command's Markdown summary, rendered as the page's body.
    pub markdown: &'a str,
    /// The figures (SVG files) to inline, in order.
    pub figures: Vec<PathBuf>,
    /// The machine and build.
    pub environment: &'a Environment,
    /// The inputs' digests.
    pub provenance: &'a Provenance,
    /// How latency was measured.
    pub timing_note: &'a str,
}

use crate::escape::html as esc;

/// The `id` of a figure's element: `fig-` and its file stem.
pub fn figure_id(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map_or(String::new(), |s| s.to_string_lossy().to_string());
    let clean: String = stem
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    format!("fig-{clean}")
}

/// An SVG file's text made fit to inline: no XML declaration or doctype before `<svg`, and a
/// `viewBox` so it scales with the page.
fn inline_svg(text: &str) -> Option<String> {
    let start = text.find("<svg")?;
    let svg = &text[start..];
    let end = svg.rfind("</svg>")? + "</svg>".len();
    let mut svg = svg[..end].to_string();
    let head_end = svg.find('>')?;
    let head = &svg[..head_end];
    if !head.contains("viewBox") {
        let attr = |name: &str| -> Option<String> {
            let i = head.find(&format!(" {name}=\""))? + name.len() + 3;
            let j = head[i..].find('"')? + i;
            Some(head[i..j].to_string())
        };
        if let (Some(w), Some(h)) = (attr("width"), attr("height")) {
            svg.insert_str(head_end, &format!(" viewBox=\"0 0 {w} {h}\""));
        }
    }
    Some(svg)
}

const STYLE: &str = "
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:0;color:#1a1a1a;background:#fff;line-height:1.45}
header{background:#17324d;color:#fff;padding:1rem 2rem}
header h1{margin:0;font-size:1.5rem}
header p{margin:.3rem 0 0;opacity:.85}
nav{padding:.5rem 2rem;background:#eef2f6;border-bottom:1px solid #d5dde6}
nav a{margin-right:1.2rem;color:#17324d}
main{padding:0 2rem 2rem;max-width:100%}
section{margin-top:1.5rem}
table{border-collapse:collapse;font-size:.82rem;margin:.6rem 0;display:block;overflow-x:auto}
th,td{border:1px solid #c8d0d9;padding:.2rem .45rem;text-align:left;white-space:nowrap}
th{background:#e4eaf0;position:sticky;top:0}
th[data-sortable]{cursor:pointer}
th[aria-sort=ascending]::after{content:' \\25B2'}
th[aria-sort=descending]::after{content:' \\25BC'}
tbody tr:nth-child(even){background:#f6f8fa}
figure{display:inline-block;margin:.8rem 1rem .8rem 0;vertical-align:top;max-width:100%}
figure svg{max-width:100%;height:auto;border:1px solid #e0e0e0}
figcaption{font-size:.85rem;color:#444}
code{background:#f0f0f0;padding:0 .2rem}
.mono{font-family:ui-monospace,monospace;font-size:.78rem}
";

/// Sorts a table by the clicked column: numbers by value (leading number of the cell), else text.
const SCRIPT: &str = "
(function(){
  function key(td){var t=td.textContent.trim();var m=t.match(/^[-+]?[0-9]*\\.?[0-9]+(e[-+]?[0-9]+)?/i);return m?parseFloat(m[0]):t.toLowerCase();}
  document.querySelectorAll('main table').forEach(function(table){
    var body=table.tBodies[0]; if(!body||!table.tHead) return;
    Array.prototype.forEach.call(table.tHead.rows[0].cells,function(th,col){
      th.setAttribute('data-sortable','');th.title='sort by this column';
      th.addEventListener('click',function(){
        var asc=th.getAttribute('aria-sort')!=='ascending';
        Array.prototype.forEach.call(th.parentNode.cells,function(c){c.removeAttribute('aria-sort');});
        th.setAttribute('aria-sort',asc?'ascending':'descending');
        var rows=Array.prototype.slice.call(body.rows);
        rows.sort(function(a,b){var x=key(a.cells[col]),y=key(b.cells[col]);
          if(typeof x!==typeof y){x=String(x);y=String(y);}
          return (x<y?-1:x>y?1:0)*(asc?1:-1);});
        rows.forEach(function(r){body.appendChild(r);});
      });
    });
  });
})();
";

fn digest_rows(p: &Provenance) -> Vec<&FileDigest> {
    p.experiment
        .iter()
        .chain(&p.datasets)
        .chain(&p.problems)
        .collect()
}

/// The Markdown summary rendered to HTML, raw HTML in it shown as text.
fn summary_html(markdown: &str) -> String {
    use pulldown_cmark::{html, Event, Options, Parser};
    let mut body = String::new();
    // raw HTML in the Markdown (an experiment name or a dataset path is the user's text) is
    // shown as text, never passed through as markup
    let events = Parser::new_ext(markdown, Options::ENABLE_TABLES).map(|e| match e {
        Event::Html(t) | Event::InlineHtml(t) => Event::Text(t),
        e => e,
    });
    html::push_html(&mut body, events);
    body
}

/// Appends every figure inline as a `<figure>`; one that cannot be read or holds no SVG is an error.
fn push_figures(o: &mut String, figures: &[PathBuf]) -> std::io::Result<()> {
    for f in figures {
        let text = std::fs::read_to_string(f)
            .map_err(|e| std::io::Error::new(e.kind(), format!("figure {}: {e}", f.display())))?;
        let svg = inline_svg(&text).ok_or_else(|| {
            std::io::Error::other(format!("figure {}: no <svg> element", f.display()))
        })?;
        let name = f
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().to_string());
        o.push_str(&format!(
            "<figure id=\"{}\">{svg}<figcaption>{}</figcaption></figure>\n",
            figure_id(f),
            esc(&name)
        ));
    }
    Ok(())
}

/// Appends the environment table's rows (machine, build, solver crates, peers).
fn push_environment_rows(o: &mut String, env: &Environment) {
    let mut row = |k: &str, v: &str| {
        o.push_str(&format!(
            "<tr><th>{}</th><td>{}</td></tr>\n",
            esc(k),
            esc(v)
        ));
    };
    row("mpcrl", &env.mpcrl_version);
    row("git commit", &env.git_commit);
    row("CPU", &env.cpu_model);
    row("cores", &env.cores.to_string());
    row("OS", &env.os);
    row("parallel jobs", &env.jobs.to_string());
    row("created", &env.created);
    for (k, v) in &env.solver_crates {
        row(k, v);
    }
    for (k, v) in &env.peers {
        row(&format!("peer: {k}"), v);
    }
}

/// Appends the inputs' digests as a table, or a note when there are none.
fn push_inputs(o: &mut String, provenance: &Provenance) {
    let digests = digest_rows(provenance);
    if digests.is_empty() {
        o.push_str("<p>No input files (everything embedded in the binary).</p>\n");
    } else {
        o.push_str(
            "<table><thead><tr><th>file</th><th>bytes</th><th>sha256</th></tr></thead><tbody>\n",
        );
        for d in digests {
            o.push_str(&format!(
                "<tr><td>{}</td><td>{}</td><td class=\"mono\">{}</td></tr>\n",
                esc(&d.path),
                d.bytes,
                esc(&d.sha256)
            ));
        }
        o.push_str("</tbody></table>\n");
    }
}

/// The page's HTML text. A figure that cannot be read or holds no SVG is an error naming it.
pub fn render(page: &Page) -> std::io::Result<String> {
    let body = summary_html(page.markdown);
    let env = page.environment;
    let mut o = String::with_capacity(body.len() + 64 * 1024);
    o.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    o.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    o.push_str(&format!("<title>{}</title>\n", esc(&page.title)));
    o.push_str(&format!("<style>{STYLE}</style>\n</head>\n<body>\n"));
    o.push_str(&format!(
        "<header><h1>{}</h1><p>mpcrl {} (commit {}), {}</p></header>\n",
        esc(&page.title),
        esc(&env.mpcrl_version),
        esc(&env.git_commit),
        esc(&env.created)
    ));
    o.push_str(
        "<nav><a href=\"#summary\">Summary</a><a href=\"#figures\">Figures</a>\
         <a href=\"#environment\">Environment</a><a href=\"#inputs\">Inputs</a>\
         <a href=\"#timing\">Timing</a></nav>\n<main>\n",
    );
    o.push_str("<section id=\"summary\">\n");
    o.push_str(&body);
    o.push_str("</section>\n<section id=\"figures\">\n<h2>Figures</h2>\n");
    push_figures(&mut o, &page.figures)?;
    o.push_str("</section>\n<section id=\"environment\">\n<h2>Environment</h2>\n<table><tbody>\n");
    push_environment_rows(&mut o, env);
    o.push_str("</tbody></table>\n</section>\n<section id=\"inputs\">\n<h2>Inputs (sha256)</h2>\n");
    push_inputs(&mut o, page.provenance);
    o.push_str(&format!(
        "</section>\n<section id=\"timing\">\n<h2>Timing note</h2>\n<p>{}</p>\n</section>\n</main>\n",
        esc(page.timing_note)
    ));
    o.push_str(&format!("<script>{SCRIPT}</script>\n</body>\n</html>\n"));
    Ok(o)
}

/// Renders `page` and writes it to `out/report.html` (whole, through a temporary file).
pub fn write(out: &Path, page: &Page) -> std::io::Result<PathBuf> {
    let path = out.join("report.html");
    crate::io::write_atomic(&path, render(page)?.as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_svg_is_inlined_without_its_declaration_and_gets_a_view_box() {
        let s = inline_svg("<?xml version=\"1.0\"?>\n<svg width=\"640\" height=\"480\" xmlns=\"http://www.w3.org/2000/svg\"><rect/></svg>\n").unwrap();
        assert!(s.starts_with("<svg width=\"640\" height=\"480\""), "{s}");
        assert!(
            s.contains("viewBox=\"0 0 640 480\"") && s.ends_with("</svg>"),
            "{s}"
        );
        assert!(inline_svg("not a figure").is_none());
    }

    #[test]
    fn raw_html_in_the_summary_is_shown_as_text() {
        let env = crate::environment::environment(1);
        let prov = Provenance::default();
        let md = "## Report `a`<img src=x onerror=alert(1)>`\n\n<script>alert(2)</script>\n";
        let page = Page {
            title: "t".into(),
            markdown: md,
            figures: Vec::new(),
            environment: &env,
            provenance: &prov,
            timing_note: "n",
        };
        let html = render(&page).unwrap();
        assert!(
            !html.contains("<img") && !html.contains("<script>alert"),
            "{html}"
        );
        assert!(html.contains("&lt;img src=x"), "{html}");
        // the page's own script is the only one
        assert_eq!(html.matches("<script>").count(), 1);
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(
            esc("<a href=\"x\">&'"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
    }
}
