//! `report.html` in a real browser (issue 13): Debian's `chromium`, headless. The reference
//! run's page (`reports/reference/report.html`) is loaded from disk; its DOM must hold every
//! group row of `report.json` with its verified success rate, every figure of
//! `reports/reference/figures` as inline SVG, the environment, the input checksums and the timing
//! note; a screenshot of it must not be blank. A fresh run's page is sorted by a click in the
//! browser, and reads the same with scripts off.
//!
//! The browser runs with networking turned off (no proxy but a closed loopback port, no name
//! resolution, no background services), a private profile, and a time limit. Without `chromium`
//! the tests skip with a message, except under CI (or `MPCRL_REQUIRE_BROWSER=1`), where they
//! fail: `.ci/run` installs it. `MPCRL_WRITE_SCREENSHOT=PATH` keeps the screenshot (README's
//! picture is made so).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The browser's executable, or `None` (with a message) when absent and not required.
fn chromium() -> Option<PathBuf> {
    for name in ["chromium", "chromium-browser"] {
        for dir in std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()) {
            let p = dir.join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    let required = common::ci() || std::env::var("MPCRL_REQUIRE_BROWSER").is_ok_and(|v| v == "1");
    assert!(
        !required,
        "chromium not found (CI and MPCRL_REQUIRE_BROWSER=1 require it; apt-get install -y chromium)"
    );
    eprintln!("skipping: chromium not found (apt-get install -y chromium)");
    None
}

/// Runs headless chromium on `page` with `args`, within 90 s; returns its output.
fn browse(exe: &Path, page: &Path, args: &[&str]) -> Output {
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}", std::path::absolute(page).unwrap().display());
    let mut child = Command::new(exe)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-extensions",
            "--no-pings",
            "--disable-features=MediaRouter,DialMediaRouteProvider,OptimizationHints,Translate",
            "--host-resolver-rules=MAP * ~NOTFOUND",
            "--proxy-server=127.0.0.1:9",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(args)
        .arg(&url)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // read the pipes on threads so a full pipe cannot stall the browser
    let mut so = child.stdout.take().unwrap();
    let mut se = child.stderr.take().unwrap();
    let t_out = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut so, &mut v).ok();
        v
    });
    let t_err = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut se, &mut v).ok();
        v
    });
    let deadline = Instant::now() + Duration::from_secs(90);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > deadline {
            child.kill().ok();
            panic!("chromium did not finish within 90 s on {url}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    Output {
        status,
        stdout: t_out.join().unwrap(),
        stderr: t_err.join().unwrap(),
    }
}

/// The DOM after the page's scripts ran.
fn dump_dom(exe: &Path, page: &Path) -> String {
    let o = browse(exe, page, &["--dump-dom", "--virtual-time-budget=5000"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dom = String::from_utf8(o.stdout).unwrap();
    assert!(dom.contains("</html>"), "no DOM dumped: {dom:.200}");
    dom
}

/// The text of each table row of `html`: its cells' text, tags stripped.
fn rows(html: &str) -> Vec<Vec<String>> {
    let strip = |s: &str| {
        let mut o = String::new();
        let mut tag = false;
        for c in s.chars() {
            match c {
                '<' => tag = true,
                '>' => tag = false,
                c if !tag => o.push(c),
                _ => {}
            }
        }
        o.replace("&amp;", "&")
            .replace("&lt;", "<")
            .replace("&gt;", ">")
            .trim()
            .to_string()
    };
    html.split("<tr")
        .skip(1)
        .map(|r| {
            let r = &r[..r.find("</tr>").unwrap_or(r.len())];
            r.split("<td")
                .skip(1)
                .map(|c| strip(&format!("<td{c}")))
                .collect()
        })
        .filter(|c: &Vec<String>| !c.is_empty())
        .collect()
}

/// Checks that a screenshot is a picture: many colours, and much of it not the background.
fn not_blank(png_bytes: &[u8]) {
    let dec = png::Decoder::new(std::io::Cursor::new(png_bytes));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    let px = info.color_type.samples();
    assert!(px >= 3, "colour type {:?}", info.color_type);
    let pixels: Vec<&[u8]> = buf[..info.buffer_size()].chunks(px).collect();
    assert!(
        info.width >= 800 && info.height >= 600,
        "{}×{}",
        info.width,
        info.height
    );
    let bg = pixels[pixels.len() - 1];
    let differ = pixels.iter().filter(|p| p[..3] != bg[..3]).count();
    let mut colours: Vec<[u8; 3]> = pixels.iter().map(|p| [p[0], p[1], p[2]]).collect();
    colours.sort_unstable();
    colours.dedup();
    assert!(
        differ * 10 > pixels.len(),
        "only {differ} of {} pixels differ from the background",
        pixels.len()
    );
    assert!(colours.len() > 50, "only {} colours", colours.len());
}

#[test]
fn the_reference_page_shows_every_group_and_figure_in_a_browser() {
    let Some(exe) = chromium() else {
        return;
    };
    let dir = root().join("reports/reference");
    let page = dir.join("report.html");
    let html = std::fs::read_to_string(&page).unwrap();
    // self-contained: nothing to fetch
    for needle in [
        "<link",
        "<img",
        "<iframe",
        "@import",
        "src=\"http",
        "href=\"http",
        "url(http",
    ] {
        assert!(!html.contains(needle), "the page refers out: `{needle}`");
    }
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let dom = dump_dom(&exe, &page);
    let table = rows(&dom);
    // every group: one row with its key, its episodes stabilised and its verified success rate
    let groups = report["groups"].as_array().unwrap();
    assert!(groups.len() >= 30, "{} groups", groups.len());
    for g in groups {
        let n = g["horizon_steps"].as_u64().unwrap();
        let rate = format!("{:.1} %", 100.0 * g["success_rate"].as_f64().unwrap());
        let found = table
            .iter()
            .filter(|c| {
                c.len() > 15
                    && c[0].contains(&format!("(N={n})"))
                    && c[1] == g["controller"].as_str().unwrap()
                    && c[2] == g["critic"].as_str().unwrap()
                    && c[3] == g["backend"].as_str().unwrap()
                    && c.iter().any(|x| x.starts_with(&rate))
            })
            .count();
        assert_eq!(
            found, 1,
            "group row {g:.120} found {found} times (rate {rate})"
        );
    }
    // the paper's claims (every hypothesis of the report's claims) and the replay rows are there too
    assert!(dom.contains("The paper's claims as hypotheses"));
    for f in report["claims"]["families"].as_array().unwrap() {
        let id = f["hypothesis"].as_str().unwrap();
        let n = table.iter().filter(|c| c[0] == id).count();
        // its family row and one row per test (the not testable ones too), and for the cost
        // claims one per-start row per test
        let per_test = if id.ends_with("-below-mpc") || id == "sql-below-rql" {
            2
        } else {
            1
        };
        let tests = f["tests"].as_u64().unwrap() + f["not_testable"].as_u64().unwrap();
        assert_eq!(n, 1 + per_test * tests as usize, "{id}");
    }
    let replays = report["replay"].as_array().unwrap().len();
    assert!(replays > 0 && dom.contains("Replay over"));
    // every figure written by the run, inline
    let mut figures: Vec<String> = std::fs::read_dir(dir.join("figures"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".svg"))
        .collect();
    figures.sort();
    assert!(figures.len() >= 10, "{figures:?}");
    for f in &figures {
        let id = format!(
            "id=\"fig-{}\"",
            f.trim_end_matches(".svg").replace(['_', '.'], "-")
        );
        let at = dom
            .find(&id)
            .unwrap_or_else(|| panic!("figure {f} missing ({id})"));
        let rest = &dom[at..];
        let svg = rest.find("<svg").unwrap();
        assert!(
            svg < rest.find("</figure>").unwrap(),
            "figure {f} holds no inline SVG"
        );
    }
    assert_eq!(dom.matches("<figure").count(), figures.len());
    // environment, input checksums, timing note
    let env = &report["environment"];
    assert!(dom.contains(env["git_commit"].as_str().unwrap()));
    assert!(dom.contains(env["cpu_model"].as_str().unwrap()));
    let prov = &report["provenance"];
    let mut digests = 0;
    for d in prov["datasets"]
        .as_array()
        .unwrap()
        .iter()
        .chain(prov["problems"].as_array().unwrap())
        .chain(prov["experiment"].as_object().map(|_| &prov["experiment"]))
    {
        assert!(dom.contains(d["sha256"].as_str().unwrap()), "{d}");
        digests += 1;
    }
    assert!(digests > 0);
    let note = report["timing_note"].as_str().unwrap();
    assert!(dom.contains(&note[..60]), "timing note missing");
    // the script ran: every head of a table with a body became sortable
    assert!(dom.contains("data-sortable=\"\""));

    // a screenshot that is not blank
    let shot = tempfile::tempdir().unwrap();
    let png = shot.path().join("page.png");
    let o = browse(
        &exe,
        &page,
        &[
            &format!("--screenshot={}", png.display()),
            "--window-size=1280,1600",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&png).unwrap();
    not_blank(&bytes);
    if let Some(keep) = std::env::var_os("MPCRL_WRITE_SCREENSHOT") {
        std::fs::write(&keep, &bytes).unwrap();
    }
}

#[test]
fn a_fresh_runs_page_sorts_by_a_click_and_reads_with_scripts_off() {
    let Some(exe) = chromium() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("small.toml");
    std::fs::write(
        &cfg,
        std::fs::read_to_string(root().join("experiments/paper.toml"))
            .unwrap()
            .replace("duration = 20.0", "duration = 2.0")
            .replace("runs = 5", "runs = 1")
            .replace(
                "backends = [\"sqp\", \"sqp-rti\", \"lbfgs\", \"nelder-mead\", \"panoc\"]",
                "backends = [\"sqp\", \"lbfgs\"]",
            ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args([
            "run",
            "--quiet",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = out.join("report.html");
    let html = std::fs::read_to_string(&page).unwrap();
    // with scripts off (headless chromium's dump needs scripts, so the page's one script is
    // removed instead): the same tables, heads not marked sortable, and a picture
    let start = html.rfind("<script>").unwrap();
    let end = html.rfind("</script>").unwrap() + "</script>".len();
    let noscript = out.join("noscript.html");
    std::fs::write(&noscript, format!("{}{}", &html[..start], &html[end..])).unwrap();
    assert!(!std::fs::read_to_string(&noscript)
        .unwrap()
        .contains("<script"));
    let plain = dump_dom(&exe, &noscript);
    assert!(!plain.contains("data-sortable=\"\""));
    let groups = rows(&plain).iter().filter(|c| c.len() > 15).count();
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(groups, report["groups"].as_array().unwrap().len());
    let png = out.join("noscript.png");
    let o = browse(
        &exe,
        &noscript,
        &[
            &format!("--screenshot={}", png.display()),
            "--window-size=1280,1600",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    not_blank(&std::fs::read(&png).unwrap());
    // a click on the group table's "cost mean ± std" head (column 5) sorts by cost, ascending
    let clicked = out.join("clicked.html");
    std::fs::write(
        &clicked,
        html.replace(
            "</body>",
            "<script>document.querySelector('main table').tHead.rows[0].cells[4].click();</script></body>",
        ),
    )
    .unwrap();
    let dom = dump_dom(&exe, &clicked);
    let costs: Vec<f64> = rows(&dom)
        .iter()
        .filter(|c| c.len() > 15)
        .map(|c| c[4].split(' ').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(costs.len(), groups);
    assert!(
        costs.windows(2).all(|w| w[0] <= w[1]),
        "not sorted: {costs:?}"
    );
    let unsorted: Vec<f64> = report["groups"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["accumulated_cost"]["mean"].as_f64().unwrap())
        .collect();
    assert!(
        unsorted.windows(2).any(|w| w[0] > w[1]),
        "the report's own order is already sorted: the click shows nothing"
    );
    assert!(dom.contains("aria-sort=\"ascending\""));
}
