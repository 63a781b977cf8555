//! Each malformed scenario under `tests/scenarios/malformed/` is refused with the message its
//! `# expect:` lines give (and at the line its `# line:` gives), through the library and
//! through `dcm scenario check`; never a panic.

mod common;

use common::{dcm, repo_root, toml_files};
use dcm_core::Scenario;

struct Expectation {
    substrings: Vec<String>,
    line: Option<usize>,
}

fn expectation(text: &str) -> Expectation {
    let substrings = text.lines().filter_map(|l| l.strip_prefix("# expect: ")).map(str::to_string).collect();
    let line = text.lines().find_map(|l| l.strip_prefix("# line: ")).map(|n| n.trim().parse().expect("line number"));
    Expectation { substrings, line }
}

#[test]
fn every_malformed_scenario_is_refused_with_its_message() {
    let files = toml_files("tests/scenarios/malformed");
    assert!(files.len() >= 12, "at least 12 malformed scenarios, found {}", files.len());
    let mut wrong = Vec::new();
    for file in files {
        let text = std::fs::read_to_string(&file).expect("read");
        let want = expectation(&text);
        assert!(!want.substrings.is_empty(), "{} has no `# expect:` line", file.display());
        let error = match Scenario::load(&file) {
            Ok(_) => {
                wrong.push(format!("{} was accepted", file.display()));
                continue;
            }
            Err(e) => e,
        };
        let message = error.to_string();
        if !message.starts_with(&file.display().to_string()) {
            wrong.push(format!("does not name the file: {message}"));
        }
        for s in &want.substrings {
            if !message.contains(s.as_str()) {
                wrong.push(format!("expected `{s}` in `{message}`"));
            }
        }
        if want.line.is_some() && error.line != want.line {
            wrong.push(format!("expected line {:?} in `{message}`", want.line));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn dcm_scenario_check_fails_and_reports_on_stderr() {
    let files = toml_files("tests/scenarios/malformed");
    let mut args =
        vec!["scenario".to_string(), "check".to_string(), "examples/scenarios/box_translate_rotate.toml".to_string()];
    args.extend(files.iter().map(|p| p.display().to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = dcm(&args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "exit code; stderr:\n{stderr}");
    assert!(stdout.contains(&format!("1 of {} scenario files valid", files.len() + 1)), "{stdout}");
    assert_eq!(stderr.lines().filter(|l| l.starts_with("error: ")).count(), files.len(), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_missing_file_is_an_error_not_a_panic() {
    let out = dcm(&["scenario", "check", "no/such/file.toml"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no/such/file.toml") && stderr.contains("cannot read"), "{stderr}");
    let _ = repo_root();
}
