//! The report's one page per sweep (`index.html`) in a real browser: headless Chromium (Debian's
//! package; `make test` installs it where it can) opens the page of a committed sweep's report, every
//! image loads, and its screenshot is not blank. Where no browser is installed and none can be (not
//! root, no apt-get), the browser part says so and the rest still runs.

mod common;

use std::path::{Path, PathBuf};

use common::*;

fn browser() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser", "google-chrome", "google-chrome-stable"]
        .iter()
        .flat_map(|name| std::env::split_paths(&path).map(move |dir| dir.join(name)))
        .find(|p| p.is_file())
}

/// Why no browser can be installed here, or None where one could be (`make browser`).
fn cannot_install() -> Option<String> {
    let root = unsafe { libc::geteuid() } == 0;
    let apt = Path::new("/usr/bin/apt-get").is_file();
    match (root, apt) {
        (true, true) => None,
        (false, _) => Some("not root, so `apt-get install chromium` cannot run".into()),
        (true, false) => Some("no apt-get on this machine".into()),
    }
}

/// The `src` and `href` targets of a page (relative links only).
fn links(html: &str, attribute: &str) -> Vec<String> {
    let key = format!("{attribute}=\"");
    html.split(&key).skip(1).filter_map(|rest| rest.split('"').next()).map(|l| l.replace("&amp;", "&").replace("&quot;", "\"")).collect()
}

#[test]
fn the_reports_page_shows_every_figure_and_opens_in_a_real_browser() {
    let out = tempfile::tempdir().unwrap();
    let report = lierl().args(["report", "experiments/results/study_direct_box_bound", "--out"]).arg(out.path()).output().unwrap();
    assert!(report.status.success(), "{}", stderr(&report));
    let dir = out.path().join("study_direct_box_bound");
    let page = dir.join("index.html");
    let html = std::fs::read_to_string(&page).unwrap();
    // Every figure the report drew is on the page, every link leads to a file the report wrote.
    let images = links(&html, "src");
    let pngs: Vec<String> = std::fs::read_dir(&dir).unwrap().flatten().filter_map(|e| e.file_name().into_string().ok()).filter(|n| n.ends_with(".png")).collect();
    assert!(pngs.len() >= 9, "{pngs:?}");
    for png in &pngs {
        assert!(images.contains(png), "{png} is not on the page");
    }
    for link in images.iter().chain(links(&html, "href").iter()) {
        assert!(!link.contains("://") && dir.join(link).is_file(), "{link}: not a file of the report");
    }
    assert!(html.contains("task direct, final success rate by action"), "the headline");
    assert!(html.contains("<table>") && html.contains("<h2>"), "the Markdown tables are shown as tables");
    assert!(!html.contains("http://") && !html.contains("https://"), "nothing from elsewhere: readable offline");

    let Some(browser) = browser() else {
        match cannot_install() {
            Some(why) => {
                eprintln!("the browser part of this test did not run: no Chromium, and {why}");
                return;
            }
            None => panic!("no Chromium on PATH, and one can be installed here: run `make browser` (apt-get install chromium)"),
        }
    };
    let url = format!("file://{}", page.display());
    let run = |args: &[&str]| {
        let output = std::process::Command::new(&browser)
            .args(["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--virtual-time-budget=10000"])
            .args(args)
            .arg(&url)
            .output()
            .unwrap();
        assert!(output.status.success(), "{}: {}", browser.display(), stderr(&output));
        output
    };
    let dom = String::from_utf8_lossy(&run(&["--dump-dom"]).stdout).into_owned();
    let count = images.len();
    assert!(dom.contains(&format!("data-images=\"{count}/{count}\"")), "not every one of the {count} images loaded: {}", dom.lines().find(|l| l.contains("data-images")).unwrap_or("no count"));
    let shot = out.path().join("shot.png");
    run(&["--window-size=1280,2000", &format!("--screenshot={}", shot.display())]);
    let picture = image::open(&shot).unwrap().to_rgb8();
    assert_eq!(picture.dimensions(), (1280, 2000));
    // Not blank: a good part of the page is not the white background, in many colours (the heatmaps).
    let inked = picture.pixels().filter(|p| p.0.iter().any(|c| *c < 200)).count();
    let colours: std::collections::BTreeSet<[u8; 3]> = picture.pixels().map(|p| p.0).collect();
    assert!(inked > 1280 * 2000 / 50 && colours.len() > 200, "a blank screenshot: {inked} inked pixels, {} colours", colours.len());
}
