//! End-to-end tests of `socialstar suite`: every policy runs the same test layouts of each family,
//! the outputs do not depend on the thread count, Social A*'s bars are judged against the
//! baselines, `socialstar eval --family` reproduces a suite row, and bad flags name what is wrong.

use std::path::Path;
use std::process::{Command, Output};

fn socialstar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_socialstar")).args(args).output().expect("run socialstar")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).to_string()
}

fn rows(path: &Path) -> Vec<csv::StringRecord> {
    csv::Reader::from_path(path).unwrap().records().map(|r| r.unwrap()).collect()
}

#[test]
fn suite_runs_every_policy_on_the_same_layouts_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let run = |out: &Path, threads: &str| {
        let args = [
            "suite",
            "--seeds",
            "3",
            "--family",
            "corridor",
            "--family",
            "paper_s3",
            "--policy",
            "social-astar",
            "--policy",
            "sfm",
            "--policy",
            "astar-follow",
            "--threads",
            threads,
            "--out",
        ];
        let mut args: Vec<&str> = args.to_vec();
        args.push(out.to_str().unwrap());
        let o = socialstar(&args);
        assert!(o.status.success(), "{}", text(&o.stderr));
        text(&o.stdout)
    };
    let stdout = run(&a, "2");
    run(&b, "1");
    for f in ["suite.md", "suite.csv", "bars.csv", "metrics/corridor/sfm.json", "figures/suite-paper_s3.svg"] {
        let (x, y) = (std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap());
        assert!(x == y, "{f} differs between 1 and 2 threads");
    }
    // Two families × three policies, three episodes each.
    let table = rows(&a.join("suite.csv"));
    assert_eq!(table.len(), 6);
    assert!(table.iter().all(|r| r[14].parse::<usize>().unwrap() == 3), "episodes column");
    // Social A* is judged on both families, paper_s3 with its own time bars.
    for needle in ["corridor: success ≥ 0.95", "success ≥ the best baseline's", "paper_s3: longest trial (paper_s3)"]
    {
        assert!(stdout.contains(needle), "{needle} not in\n{stdout}");
    }
    let md = text(&std::fs::read(a.join("suite.md")).unwrap());
    assert!(md.contains("## corridor") && md.contains("figures/suite-corridor.svg"), "{md}");
    // The metrics of a family row are what `socialstar eval --family` measures on those layouts.
    let eval_out = dir.path().join("eval");
    let o = socialstar(&[
        "eval",
        "--family",
        "corridor",
        "--policy",
        "sfm",
        "--episodes",
        "3",
        "--out",
        eval_out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let from_eval: serde_json::Value =
        serde_json::from_slice(&std::fs::read(eval_out.join("metrics.json")).unwrap()).unwrap();
    let from_suite: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("metrics/corridor/sfm.json")).unwrap()).unwrap();
    assert_eq!(from_eval["per_episode"], from_suite["per_episode"]);
}

#[test]
fn bad_suite_flags_say_what_is_wrong() {
    let cases: [(&[&str], &str); 4] = [
        (&["suite", "--family", "nowhere"], "unknown family"),
        (&["suite", "--policy", "nobody"], "unknown policy"),
        (&["suite", "--seeds", "0"], "--seeds must be in"),
        (&["eval", "--family", "nowhere", "--policy", "sfm"], "unknown family"),
    ];
    for (args, needle) in cases {
        let o = socialstar(args);
        assert!(!o.status.success(), "{args:?} should fail");
        let err = text(&o.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    let o = socialstar(&["suite", "--list"]);
    assert!(o.status.success());
    let list = text(&o.stdout);
    for family in ["circle_20", "square_crossing", "corridor", "overtaking", "door", "corner", "groups", "paper_s4"] {
        assert!(list.contains(family), "{family} not listed");
    }
}
