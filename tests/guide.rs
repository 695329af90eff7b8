//! `docs/adding-a-module.md` points at the lines of a real module: every link of the form
//! ``[`path:N`](../path#LN) `snippet` `` must land on the one line containing the snippet
//! (a snippet on several lines is refused as ambiguous), so the guide cannot drift from the
//! code it walks through.

use std::path::Path;

#[test]
fn every_line_the_guide_links_holds_what_it_names() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let guide = std::fs::read_to_string(root.join("docs/adding-a-module.md")).unwrap();
    let (mut checked, mut wrong) = (0, Vec::new());
    let mut rest = guide.as_str();
    // Each link: "](../PATH#LN)" followed by whitespace and a `snippet`.
    while let Some(i) = rest.find("](../") {
        rest = &rest[i + 5..];
        let close = rest.find(')').unwrap();
        let target = &rest[..close];
        let after = rest[close + 1..].trim_start();
        let Some((path, line)) = target.split_once("#L") else {
            continue; // a link to a whole file
        };
        let snippet = after
            .strip_prefix('`')
            .and_then(|s| s.split_once('`'))
            .map(|(s, _)| s)
            .unwrap_or_else(|| panic!("the link to {target} names no `snippet`"));
        let n: usize = line.parse().unwrap();
        let text = std::fs::read_to_string(root.join(path)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let found = lines
            .iter()
            .position(|l| l.contains(snippet))
            .map(|k| k + 1);
        // An anchor must name one line: a snippet on several could be moved to the wrong one.
        let holding = lines.iter().filter(|l| l.contains(snippet)).count();
        if holding > 1 {
            wrong.push(format!(
                "{path}: `{snippet}` is on {holding} lines; name the line by a longer snippet"
            ));
        }
        if !lines.get(n - 1).is_some_and(|l| l.contains(snippet)) {
            wrong.push(format!(
                "{path}:{n} does not hold `{snippet}` (first found at line {found:?}; python3 scripts/guide_links.py moves the links)"
            ));
        }
        checked += 1;
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    assert!(checked >= 20, "only {checked} links checked");
}
