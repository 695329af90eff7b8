//! `docs/adding-a-module.md` points at the code of a real module: every link of the form
//! ``[`name`](../path) `snippet` `` must name a file that holds the snippet on exactly one line
//! (anchored to text, not to a line number, so that an edit elsewhere in the file does not
//! move it; a snippet on several lines is refused as ambiguous), so the guide cannot drift
//! from the code it walks through.

use std::path::Path;

/// The links of `guide` checked against the files `read` gives: how many, and what is wrong.
fn check(guide: &str, read: impl Fn(&str) -> Option<String>) -> (usize, Vec<String>) {
    let (mut checked, mut wrong) = (0, Vec::new());
    let mut rest = guide;
    // Each link: "](../PATH)" followed by whitespace and a `snippet`.
    while let Some(i) = rest.find("](../") {
        rest = &rest[i + 5..];
        let close = rest.find(')').unwrap_or(rest.len());
        let path = &rest[..close];
        checked += 1;
        if path.contains('#') {
            wrong.push(format!("{path}: anchor to a snippet, not a line number"));
            continue;
        }
        let after = rest[close..].trim_start_matches(')').trim_start();
        let Some(snippet) = after
            .strip_prefix('`')
            .and_then(|s| s.split_once('`'))
            .map(|(s, _)| s)
        else {
            wrong.push(format!("the link to {path} names no `snippet`"));
            continue;
        };
        let Some(text) = read(path) else {
            wrong.push(format!("{path}: no such file"));
            continue;
        };
        let holding = text.lines().filter(|l| l.contains(snippet)).count();
        if holding != 1 {
            wrong.push(format!(
                "{path}: `{snippet}` is on {holding} lines; a link names one line by a snippet \
                 found once"
            ));
        }
    }
    (checked, wrong)
}

#[test]
fn every_snippet_the_guide_links_is_on_one_line_of_its_file() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let guide = std::fs::read_to_string(root.join("docs/adding-a-module.md")).unwrap();
    let (checked, wrong) = check(&guide, |p| std::fs::read_to_string(root.join(p)).ok());
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    assert!(checked >= 20, "only {checked} links checked");
}

#[test]
fn ambiguous_missing_and_line_number_anchors_are_refused() {
    let file = "fn a() {}\nfn a() {}\nfn b() {}\n";
    let read = |p: &str| (p == "x.rs").then(|| file.to_string());
    let guide = "[x](../x.rs) `fn b()` [x](../x.rs) `fn a()` [x](../x.rs) `fn c()` \
                 [x](../x.rs#L3) `fn b()` [y](../y.rs) `fn b()` [x](../x.rs) no snippet";
    let (checked, wrong) = check(guide, read);
    assert_eq!(checked, 6);
    assert_eq!(wrong.len(), 5, "{wrong:#?}");
    assert!(wrong[0].contains("`fn a()` is on 2 lines"));
    assert!(wrong[1].contains("`fn c()` is on 0 lines"));
    assert!(wrong[2].contains("line number"));
    assert!(wrong[3].contains("no such file"));
    assert!(wrong[4].contains("names no"));
}
