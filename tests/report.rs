//! End-to-end tests of `socialstar report`: the tables have the paper's rows and columns, every
//! policy completes every scenario, two runs write the same bytes (whatever the thread count),
//! a report row equals what `socialstar eval` measures, and bad flags fail with a message that
//! names what is wrong. `--circle-episodes` keeps them quick; the 500-episode run is for users.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const MANIFEST: &str = env!("CARGO_MANIFEST_DIR");
const POLICIES: [&str; 5] = ["social-astar", "sarl-star", "orca", "sfm", "astar-follow"];
const LABELS: [&str; 5] = ["Social A*", "SARL*", "ORCA", "SFM", "A* follow"];
const SCENARIOS: [&str; 5] = ["paper_s1", "paper_s2", "paper_s3", "paper_s4", "circle_crossing"];

fn socialstar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_socialstar")).args(args).output().expect("run socialstar")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).to_string()
}

fn report(out: &Path, circle_episodes: &str, extra: &[&str]) -> Output {
    // The suite and the start sweep at their smallest: their own tests check them in full.
    let mut args = vec![
        "report",
        "--out",
        out.to_str().unwrap(),
        "--circle-episodes",
        circle_episodes,
        "--suite-seeds",
        "1",
        "--sweep-layouts",
        "1",
    ];
    args.extend_from_slice(extra);
    socialstar(&args)
}

/// Every file under `dir`, by path relative to it.
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// (header, rows) of a CSV file.
fn csv_file(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r.records().map(|rec| rec.unwrap().iter().map(String::from).collect()).collect();
    (header, rows)
}

/// Whether SARL* has a model shipped (then the report must run it).
fn sarl_shipped() -> bool {
    Path::new(MANIFEST).join("configs/models/sarl-star.safetensors").is_file()
}

/// Whether IARL has a model shipped.
fn iarl_shipped() -> bool {
    Path::new(MANIFEST).join("configs/models/iarl.safetensors").is_file()
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

#[test]
fn report_has_the_papers_tables_runs_every_policy_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let o = report(&a, "4", &["--threads", "2"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let o2 = report(&b, "4", &["--threads", "1"]);
    assert!(o2.status.success(), "{}", text(&o2.stderr));
    let stdout = text(&o.stdout);
    assert!(stdout.contains("circle_crossing: success over 4 episodes"), "{stdout}");
    assert!(stdout.contains("paper_s3: longest trial"), "{stdout}");
    assert!(stdout.contains("scenario families: every bar of the suite"), "{stdout}");

    // Byte-identical, whatever the thread count and the output folder.
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (path, bytes) in &fa {
        assert!(bytes == &fb[path], "{} differs between two runs", path.display());
    }
    for name in ["index.md", "table2.csv", "table5.md", "circle_crossing.csv", "episodes.csv"] {
        assert!(fa.contains_key(Path::new(name)), "no {name}");
    }

    // Tables 2 and 3: the paper's rows in its order, our column beside the paper's.
    let sarl = sarl_shipped();
    for t in ["table2.csv", "table3.csv"] {
        let (header, rows) = csv_file(&a.join(t));
        assert_eq!(
            header,
            strings(&[
                "Metric",
                "Social A*",
                "Social A* (paper)",
                "SARL*",
                "SARL* (paper)",
                "ORCA",
                "SFM",
                "A* follow"
            ])
        );
        let first: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
        assert_eq!(
            first,
            [
                "Number of humans",
                "Starting position x_0",
                "Destination x_g",
                "Minimum distance to pedestrians (meters), edge to edge",
                "Minimum distance to pedestrians (meters), centre to centre",
                "Path length (meters)",
                "Navigation time (seconds)",
                "Successful trials (not in the paper)",
            ]
        );
        assert_eq!(rows[0][2], "7");
        for row in &rows[3..6] {
            for c in [1, 2, 4, 5, 6, 7] {
                row[c].parse::<f64>().unwrap_or_else(|_| panic!("{t}: `{}` in {:?}", row[c], row));
            }
            assert_eq!(row[3].parse::<f64>().is_ok(), sarl, "{t}: SARL* cell `{}`", row[3]);
        }
    }
    let (_, rows) = csv_file(&a.join("table2.csv"));
    assert_eq!(
        (rows[1][1].as_str(), rows[2][1].as_str(), rows[2][2].as_str()),
        ("(0.0, 0.0)", "(0.0, -8.0)", "(0.0, -8.0)")
    );
    assert_eq!((rows[3][2].as_str(), rows[5][2].as_str(), rows[6][2].as_str()), ("1.1", "10.2", "26.0"));
    assert_eq!((rows[3][4].as_str(), rows[5][4].as_str(), rows[6][4].as_str()), ("0.87", "8.79", "24.0"));

    // Tables 4 and 5: Trial 1–5, time then path length, the paper's Social A*, SARL* and IARL.
    for (t, sa1, sarl1, iarl1) in [("table4.csv", "18.90", "20.97", "20.12"), ("table5.csv", "19.20", "24.10", "60.52")]
    {
        let (header, rows) = csv_file(&a.join(t));
        let mut expected = strings(&["Trial", "Seed"]);
        for group in ["Time (s)", "Path length (m)"] {
            for (name, paper) in [
                ("Social A*", true),
                ("SARL*", true),
                ("IARL", true),
                ("ORCA", false),
                ("SFM", false),
                ("A* follow", false),
            ] {
                expected.push(format!("{group}: {name}"));
                if paper {
                    expected.push(format!("{group}: {name} (paper)"));
                }
            }
        }
        assert_eq!(header, expected);
        let first: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
        assert_eq!(first, ["1", "2", "3", "4", "5", "Mean", "Successes (not in the paper)"]);
        assert_eq!((rows[0][3].as_str(), rows[0][5].as_str(), rows[0][7].as_str()), (sa1, sarl1, iarl1));
        if !iarl_shipped() {
            assert_eq!(rows[0][6], "not available", "IARL has no model shipped");
        }
        for row in &rows[..5] {
            // A time, or the outcome of a trial that did not reach the goal.
            let ok = |c: &str| c.parse::<f64>().is_ok() || ["collision", "timeout"].contains(&c);
            assert!(ok(&row[2]) && ok(&row[8]) && ok(&row[9]) && ok(&row[10]), "{t}: {row:?}");
            assert_eq!(ok(&row[4]), sarl, "{t}: SARL* cell `{}`", row[4]);
        }
    }

    // circle_crossing: one row per policy with the summary columns.
    let (header, rows) = csv_file(&a.join("circle_crossing.csv"));
    assert_eq!(
        header,
        strings(&[
            "Policy",
            "Episodes",
            "Success",
            "Collision",
            "Timeout",
            "Navigation time (s)",
            "Path length (m)",
            "Minimum distance (m), edge to edge",
            "Minimum distance (m), centre to centre",
            "Discomfort frequency",
        ])
    );
    let names: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(names, ["Social A*", "SARL*", "IARL", "ORCA", "SFM", "A* follow"]);

    // Every available policy completed every scenario: 5 trials on each paper scenario, 4 on
    // circle_crossing, each with an outcome.
    let (header, rows) = csv_file(&a.join("episodes.csv"));
    assert_eq!(&header[..4], strings(&["policy", "scenario", "seed", "outcome"]).as_slice());
    for (policy, label) in POLICIES.iter().zip(LABELS) {
        if *policy == "sarl-star" && !sarl {
            continue;
        }
        for scenario in SCENARIOS {
            let n = rows.iter().filter(|r| r[0] == *policy && r[1] == scenario).count();
            let want = if scenario == "circle_crossing" { 4 } else { 5 };
            assert_eq!(n, want, "{label} on {scenario}");
        }
    }
    assert!(rows.iter().all(|r| ["success", "collision", "timeout"].contains(&r[3].as_str())));

    // index.md: the policies, the plain verdict, the quality bar, every figure.
    let index = text(&fa[Path::new("index.md")]);
    assert!(index.contains("## Does Social A\\* beat SARL\\* on scenario 4 (the wall)?"), "{index}");
    if sarl {
        assert!(!index.contains("**Not decided: SARL"), "{index}");
        assert!(index.contains("**Yes") || index.contains("**No"), "{index}");
    } else {
        assert!(index.contains("**Not decided: SARL\\* is not available (no model shipped).**"), "{index}");
    }
    if !iarl_shipped() {
        assert!(index.contains("not available (no model shipped)"), "{index}");
    }
    assert!(index.contains("## Quality bar: ") && index.contains("met"));
    assert!(index.contains("## Scenario families (`socialstar suite`)") && index.contains("suite/suite.md"));
    assert!(index.contains("## Start-position sweep (paper_s1)"), "{index}");
    for f in ["suite/suite.md", "suite/suite.csv", "suite/figures/suite-door.svg", "start_sweep.csv"] {
        assert!(fa.contains_key(Path::new(f)), "no {f}");
    }
    assert!(fa.contains_key(Path::new("figures/paper_s1-start-sweep-social-astar.svg")));
    assert!(!index.contains(dir.path().to_str().unwrap()), "the output folder leaks into index.md");
    for path in fa.keys().filter(|p| p.starts_with("figures")) {
        let svg = text(&fa[path]);
        assert!(svg.contains("<svg") && svg.trim_end().ends_with("</svg>"), "{}", path.display());
        assert!(index.contains(&path.display().to_string()), "{} is not in index.md", path.display());
    }
    for fig in ["fig4-reward-curve-social-astar", "fig5-paper_s1-trajectories", "fig6-paper_s1-distances-social-astar"]
    {
        assert!(fa.contains_key(&PathBuf::from(format!("figures/{fig}.svg"))), "no {fig}");
    }
    let fig11 = text(&fa[Path::new("figures/fig11-paper_s4-trajectories.svg")]);
    for policy in ["Social A*", "ORCA", "SFM", "A* follow", "obstacle", "A* plan"] {
        assert!(fig11.contains(policy), "Fig. 11 lacks {policy}");
    }
}

/// A report row is what `socialstar eval` (and the evaluator, which runs the same episodes)
/// measures for the same policy, scenario and seeds.
#[test]
fn a_report_row_equals_socialstar_eval() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let checkpoint = format!("social-astar={MANIFEST}/configs/models/social-astar.safetensors");
    let o = report(&out, "1", &["--checkpoint", &checkpoint]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    assert!(index.contains(&format!("--checkpoint {checkpoint}")), "{index}");
    assert!(out.join("figures/fig4-reward-curve-social-astar.svg").is_file());
    for (policy, scenario) in [("orca", "paper_s1"), ("social-astar", "paper_s4")] {
        let eval_out = dir.path().join(format!("{policy}-{scenario}"));
        let o = socialstar(&[
            "eval",
            "--scenario",
            scenario,
            "--policy",
            policy,
            "--episodes",
            "5",
            "--out",
            eval_out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        let from_eval = std::fs::read(eval_out.join("metrics.json")).unwrap();
        let from_report = std::fs::read(out.join(format!("metrics/{scenario}/{policy}.json"))).unwrap();
        assert!(from_eval == from_report, "{policy} on {scenario}: report and eval disagree");
    }
}

#[test]
fn bad_flags_exit_non_zero_naming_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let garbage = dir.path().join("garbage.safetensors");
    std::fs::write(&garbage, b"not a model").unwrap();
    let missing = dir.path().join("missing.safetensors");
    let garbage_arg = format!("social-astar={}", garbage.display());
    let missing_arg = format!("social-astar={}", missing.display());
    let orca_arg = format!("orca={}", garbage.display());
    let iarl_arg = format!("iarl={}", garbage.display());
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (vec!["--checkpoint", "foo"], vec!["POLICY=FILE", "foo"]),
        (vec!["--checkpoint", "foo=x.safetensors"], vec!["unknown policy `foo`"]),
        (vec!["--checkpoint", &missing_arg], vec!["no such file", "missing.safetensors"]),
        (vec!["--checkpoint", &garbage_arg], vec!["garbage.safetensors"]),
        (vec!["--checkpoint", &orca_arg], vec!["`orca` is not learned"]),
        (vec!["--checkpoint", &iarl_arg], vec!["garbage"]),
        (vec!["--circle-episodes", "0"], vec!["--circle-episodes"]),
        (vec!["--threads", "0"], vec!["--threads"]),
        (vec!["--suite-seeds", "100001"], vec!["--suite-seeds"]),
        (vec!["--sweep-layouts", "1001"], vec!["--sweep-layouts"]),
    ];
    for (args, needles) in cases {
        let mut all = vec!["report", "--out", out.to_str().unwrap()];
        all.extend(&args);
        let o = socialstar(&all);
        let err = text(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
        }
    }
    assert!(!out.join("index.md").exists(), "a refused report wrote files");
}
