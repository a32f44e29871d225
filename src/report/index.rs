//! `index.html`: one page per sweep's report that shows what the report wrote — the headline, the
//! claims, every figure, the summary tables — with relative links to every file, readable offline
//! (no script or style from elsewhere). A sweep with variants gets a page that links each variant's.
//!
//! The Markdown the report writes (claims, summary, time tables, variants) is shown through a small
//! converter of the subset those files use: headings, paragraphs, lists, tables, `code`, **bold**.
//! A line at the page's foot counts the images that loaded (`data-images` on `<body>`, set on load),
//! so a browser test can read it from the page.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

pub const INDEX: &str = "index.html";

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// `code` and **bold** of one line of Markdown, the rest escaped.
fn inline(text: &str) -> String {
    let mut out = String::new();
    for (k, part) in text.split('`').enumerate() {
        if k % 2 == 1 {
            let _ = write!(out, "<code>{}</code>", escape(part));
            continue;
        }
        for (j, piece) in escape(part).split("**").enumerate() {
            if j % 2 == 1 {
                let _ = write!(out, "<strong>{piece}</strong>");
            } else {
                out.push_str(piece);
            }
        }
    }
    out
}

/// The subset of Markdown the report writes, as HTML.
pub fn markdown(text: &str) -> String {
    let mut html = String::new();
    let mut paragraph: Vec<&str> = Vec::new();
    let mut list = false;
    let mut table: Vec<Vec<String>> = Vec::new();
    let flush_paragraph = |html: &mut String, paragraph: &mut Vec<&str>| {
        if !paragraph.is_empty() {
            let _ = writeln!(html, "<p>{}</p>", inline(&paragraph.join(" ")));
            paragraph.clear();
        }
    };
    let flush_table = |html: &mut String, table: &mut Vec<Vec<String>>| {
        if table.is_empty() {
            return;
        }
        html.push_str("<table>\n");
        for (k, row) in table.iter().enumerate() {
            let tag = if k == 0 { "th" } else { "td" };
            html.push_str("<tr>");
            for cell in row {
                let _ = write!(html, "<{tag}>{}</{tag}>", inline(cell));
            }
            html.push_str("</tr>\n");
        }
        html.push_str("</table>\n");
        table.clear();
    };
    for line in text.lines() {
        let trimmed = line.trim();
        let is_row = trimmed.starts_with('|') && trimmed.ends_with('|') && trimmed.len() > 1;
        if !is_row {
            flush_table(&mut html, &mut table);
        }
        let item = trimmed.strip_prefix("- ").or_else(|| trimmed.strip_prefix("* "));
        if list && item.is_none() && !(line.starts_with("  ") && !trimmed.is_empty()) {
            html.push_str("</ul>\n");
            list = false;
        }
        if is_row {
            flush_paragraph(&mut html, &mut paragraph);
            let cells: Vec<String> = trimmed[1..trimmed.len() - 1].split('|').map(|c| c.trim().to_string()).collect();
            // The separator line under the header (|---|:--:|).
            if !cells.iter().all(|c| !c.is_empty() && c.chars().all(|ch| matches!(ch, '-' | ':'))) {
                table.push(cells);
            }
        } else if let Some(level) = trimmed.strip_prefix('#').map(|_| trimmed.chars().take_while(|c| *c == '#').count()).filter(|l| *l <= 6) {
            flush_paragraph(&mut html, &mut paragraph);
            let _ = writeln!(html, "<h{0}>{1}</h{0}>", (level + 1).min(6), inline(trimmed[level..].trim()));
        } else if let Some(item) = item {
            flush_paragraph(&mut html, &mut paragraph);
            if !list {
                html.push_str("<ul>\n");
                list = true;
            }
            let _ = writeln!(html, "<li>{}</li>", inline(item));
        } else if trimmed.is_empty() {
            flush_paragraph(&mut html, &mut paragraph);
        } else if list {
            // A list item's continuation line.
            let _ = writeln!(html, "{}", inline(trimmed));
        } else {
            paragraph.push(trimmed);
        }
    }
    flush_paragraph(&mut html, &mut paragraph);
    flush_table(&mut html, &mut table);
    if list {
        html.push_str("</ul>\n");
    }
    html
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1280px;margin:2em auto;padding:0 1em;color:#222}\
img{max-width:100%;border:1px solid #ddd;margin:.5em 0}table{border-collapse:collapse;margin:.5em 0;font-size:90%}\
td,th{border:1px solid #ccc;padding:.2em .5em;text-align:left}th{background:#f4f4f4}code{background:#f4f4f4;padding:0 .2em}\
.headline{background:#f7f7ff;border-left:4px solid #55c;padding:.5em 1em}section{margin-top:2em}";

/// The script that counts the images that loaded, at the page's load event, into `data-images` on
/// `<body>` ("loaded/total") and the page's last line.
const COUNT_IMAGES: &str = "window.addEventListener('load',function(){var i=document.images,n=0;\
for(var k=0;k<i.length;k++){if(i[k].complete&&i[k].naturalWidth>0)n++;}\
document.body.setAttribute('data-images',n+'/'+i.length);\
document.getElementById('loaded').textContent=n+' of '+i.length+' images loaded';});";

fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n{body}\
         <p id=\"loaded\"></p>\n<script>{COUNT_IMAGES}</script>\n</body>\n</html>\n",
        escape(title)
    )
}

fn relative<'a>(target: &Path, path: &'a Path) -> Option<String> {
    path.strip_prefix(target).ok().and_then(|p| p.to_str()).map(str::to_string)
}

/// The figures of a report in the order a reader looks at them, each group with its heading.
const GROUPS: [(&str, &str); 7] = [
    ("heatmap_", "Heatmaps: every state × action cell and the marginals"),
    ("curves_", "Learning curves"),
    ("time_table_", "Time table"),
    ("profile", "Performance profiles and optimality gaps"),
    ("optimality", ""),
    ("diagnostics/", "Training diagnostics"),
    ("compare_", "Each variant against the baseline: every seed's learning curve"),
];

/// Writes `target/index.html` for a sweep's report: `headline` (the terminal's lines), then the
/// claims, the figures (PNG; their SVGs linked), the summary and time tables, every file linked.
pub fn write(target: &Path, title: &str, headline: &[String], notes: &[String], files: &[PathBuf]) -> Result<PathBuf> {
    // The terminal's lines name files by the path the report was given; the page, by its own place.
    let here = format!("{}/", target.display());
    let local = |line: &str| escape(&line.replace(&here, ""));
    let mut body = format!("<h1>{}</h1>\n<div class=\"headline\">\n", escape(title));
    for line in headline {
        let _ = writeln!(body, "<p>{}</p>", local(line));
    }
    body.push_str("</div>\n");
    let names: Vec<String> = files.iter().filter_map(|p| relative(target, p)).collect();
    let read = |name: &str| fs::read_to_string(target.join(name)).ok();
    let variants: Vec<&String> = names.iter().filter(|n| n.ends_with(&format!("/{INDEX}"))).collect();
    if !variants.is_empty() {
        body.push_str("<section>\n<h2>Variants</h2>\n<ul>\n");
        for v in variants {
            let _ = writeln!(body, "<li><a href=\"{0}\">{1}</a></li>", escape(v), escape(v.trim_end_matches(&format!("/{INDEX}"))));
        }
        body.push_str("</ul>\n</section>\n");
    }
    for name in names.iter().filter(|n| n.starts_with("claims_") && n.ends_with(".md")) {
        if let Some(text) = read(name) {
            let _ = write!(body, "<section>\n{}</section>\n", markdown(&text));
        }
    }
    let mut shown = std::collections::BTreeSet::new();
    for (prefix, heading) in GROUPS {
        let pngs: Vec<&String> = names.iter().filter(|n| n.starts_with(prefix) && n.ends_with(".png") && !shown.contains(*n)).collect();
        if pngs.is_empty() {
            continue;
        }
        if !heading.is_empty() {
            let _ = writeln!(body, "<section>\n<h2>{heading}</h2>");
        }
        for png in pngs {
            let svg = png.trim_end_matches(".png").to_string() + ".svg";
            let link = if names.contains(&svg) { format!(" (<a href=\"{0}\">SVG</a>)", escape(&svg)) } else { String::new() };
            let _ = writeln!(body, "<figure><img src=\"{0}\" alt=\"{0}\"><figcaption><a href=\"{0}\">{0}</a>{link}</figcaption></figure>", escape(png));
            shown.insert(png.clone());
        }
        if !heading.is_empty() {
            body.push_str("</section>\n");
        }
    }
    for name in names.iter().filter(|n| (n.starts_with("time_table_") || n.as_str() == "summary.md" || n.as_str() == "variants.md") && n.ends_with(".md")) {
        if let Some(text) = read(name) {
            let _ = write!(body, "<section>\n{}</section>\n", markdown(&text));
        }
    }
    if !notes.is_empty() {
        body.push_str("<section>\n<h2>Notes</h2>\n<ul>\n");
        for note in notes {
            let _ = writeln!(body, "<li>{}</li>", local(note));
        }
        body.push_str("</ul>\n</section>\n");
    }
    body.push_str("<section>\n<h2>Every file</h2>\n<ul>\n");
    for name in &names {
        let _ = writeln!(body, "<li><a href=\"{0}\">{0}</a></li>", escape(name));
    }
    body.push_str("</ul>\n</section>\n");
    let path = target.join(INDEX);
    fs::write(&path, page(title, &body)).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}
