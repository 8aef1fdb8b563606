//! The code references a newcomer follows: every `src/….rs:LINE` in
//! docs/architecture.md's "Follow one telegram" table names a line that calls
//! or defines one of the names its row gives (line numbers drift with every
//! edit; this says which row to fix), and every `….rs` path CONTRIBUTING.md
//! and docs/architecture.md name exists (as written, or under `src/`).

use std::path::Path;

fn repo(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn read(p: &str) -> String {
    std::fs::read_to_string(repo(p)).unwrap_or_else(|e| panic!("{p}: {e}"))
}

/// The `backticked` spans of `text`.
fn spans(text: &str) -> Vec<&str> {
    text.split('`').skip(1).step_by(2).collect()
}

/// `name` is called or defined on `line` (`name(`, `name<`, `fn name`), not
/// merely part of a longer identifier.
fn names(line: &str, name: &str) -> bool {
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    line.match_indices(name).any(|(i, _)| {
        let before = line[..i].chars().next_back();
        let after = line[i + name.len()..].chars().next();
        before.is_none_or(|c| !ident(c))
            && (matches!(after, Some('(') | Some('<')) || line[..i].ends_with("fn "))
    })
}

#[test]
fn follow_one_telegram_points_at_the_lines_it_names() {
    let doc = read("docs/architecture.md");
    let section = doc
        .split("## Follow one telegram")
        .nth(1)
        .expect("docs/architecture.md has a \"Follow one telegram\" section");
    let section = section.split("\n## ").next().unwrap_or(section);
    let mut checked = 0;
    let mut wrong = Vec::new();
    for row in section
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains(".rs"))
    {
        // The row's names: the last segment of each backticked path that is not a file.
        let wanted: Vec<&str> = spans(row)
            .into_iter()
            .filter(|s| !s.contains(".rs") && !s.starts_with(':'))
            .filter_map(|s| s.rsplit("::").next())
            .collect();
        // A file (`src/x.rs`, `src/x.rs:N`) or another line of the one before (`:N`).
        let is_ref = |s: &&str| {
            s.contains(".rs")
                || s.strip_prefix(':')
                    .is_some_and(|n| n.bytes().all(|b| b.is_ascii_digit()))
        };
        let mut file = String::new();
        for span in spans(row).into_iter().filter(is_ref) {
            let (path, line) = match span.rsplit_once(':') {
                Some((p, l)) if l.chars().all(|c| c.is_ascii_digit()) && !l.is_empty() => (p, l),
                _ => (span, ""),
            };
            if !path.is_empty() {
                file = path.to_string();
            }
            let text = read(&file);
            if line.is_empty() {
                continue;
            }
            let n: usize = line.parse().expect("line number");
            let at = text.lines().nth(n.wrapping_sub(1)).unwrap_or("");
            checked += 1;
            if !wanted.iter().any(|w| names(at, w)) {
                wrong.push(format!("{file}:{n} is {at:?}, none of {wanted:?}"));
            }
        }
    }
    assert!(checked >= 20, "only {checked} references found");
    assert!(wrong.is_empty(), "stale references:\n{}", wrong.join("\n"));
}

#[test]
fn the_files_contributing_and_architecture_name_exist() {
    let mut missing = Vec::new();
    for doc in ["CONTRIBUTING.md", "docs/architecture.md"] {
        for span in spans(&read(doc)) {
            let path = span.split(':').next().unwrap_or(span);
            if !path.ends_with(".rs") || path.contains(' ') || path.contains('<') {
                continue;
            }
            if !repo(path).is_file() && !repo(&format!("src/{path}")).is_file() {
                missing.push(format!("{doc}: {path}"));
            }
        }
    }
    assert!(missing.is_empty(), "no such file:\n{}", missing.join("\n"));
}
