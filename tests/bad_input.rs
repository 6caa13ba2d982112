//! Every command's inputs, bad: each gets one line naming the input and the problem, and exit code 2 — no panic,
//! no backtrace, no run started and lost. Plus: a run directory in use is refused.

mod common;
use common::dexco;
use std::path::Path;

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

/// A run directory holding `runs.sqlite` made by `make`.
fn run_dir(root: &Path, name: &str, make: impl FnOnce(&Path)) -> String {
    let d = root.join(name);
    std::fs::create_dir_all(&d).unwrap();
    make(&d.join("runs.sqlite"));
    d.to_str().unwrap().to_string()
}

#[test]
fn every_bad_input_gets_one_line_and_exit_code_2() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let out_xml = t.join("s.xml").to_str().unwrap().to_string();
    let a_file = write(t, "plain_file", "not a directory\n");
    let blocked = format!("{a_file}/sub/out");
    let blocked_json = format!("{a_file}/e.json");
    let design_nan = write(t, "nan.toml", "kp = nan\n");
    let design_inf = write(t, "inf.toml", "tip_friction = inf\n");
    let design_bad = write(t, "bad.toml", "kp = = 3\n");
    let design_json = write(t, "bad.json", "{\"kp\": \"high\"}");
    let design_unknown = write(t, "unknown.toml", "[range_expand]\nthj9 = 0.5\n");
    let corrupt = run_dir(t, "corrupt", |p| {
        std::fs::write(p, b"garbage, not SQLite").unwrap()
    });
    let foreign = run_dir(t, "foreign", |p| {
        let c = rusqlite::Connection::open(p).unwrap();
        c.execute_batch("CREATE TABLE photos (id INTEGER, path TEXT);")
            .unwrap();
    });
    let truncated = run_dir(t, "truncated", |p| {
        let c = rusqlite::Connection::open(p).unwrap();
        c.execute_batch("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);")
            .unwrap();
        for i in 0..2000 {
            c.execute(
                "INSERT INTO meta VALUES (?1, ?2)",
                (format!("k{i}"), "x".repeat(100)),
            )
            .unwrap();
        }
        drop(c);
        let bytes = std::fs::read(p).unwrap();
        // Keep the header page, wipe the rest: SQLite opens it and finds the b-tree damaged.
        let mut damaged = bytes[..4096].to_vec();
        damaged.extend(std::iter::repeat_n(0xA5u8, bytes.len() - 4096));
        std::fs::write(p, damaged).unwrap();
    });
    // A run whose pinned config this dexco cannot read (as one written by another version would be).
    let other_version = t.join("other_version");
    std::fs::create_dir_all(&other_version).unwrap();
    dexco::store::Store::open(&other_version)
        .unwrap()
        .pin_config("preset = \"quick\"\nsetting_from_the_future = 1\n")
        .unwrap();
    let other_version = other_version.to_str().unwrap().to_string();
    let no_store = t.join("empty_dir");
    std::fs::create_dir_all(&no_store).unwrap();
    let no_store = no_store.to_str().unwrap().to_string();
    let cfg = |name: &str, text: &str| write(t, name, text);
    let configs: Vec<(String, &str)> = vec![
        (
            cfg("c1.toml", "[stage1]\nmppi = { horizon = 0 }\n"),
            "stage1.mppi.horizon",
        ),
        (cfg("c2.toml", "[stage1]\nsamples = 0\n"), "stage1.samples"),
        (
            cfg("c3.toml", "[stage2]\nrandom_starts = 0\n"),
            "stage2.random_starts",
        ),
        (cfg("c4.toml", "delta = nan\n"), "'delta' = NaN"),
        (cfg("c5.toml", "[reward]\nw_goal = inf\n"), "reward.w_goal"),
        (
            cfg("c6.toml", "[reward]\nomega_target = [0.0, 0.0, nan]\n"),
            "reward.omega_target",
        ),
        (
            cfg("c7.toml", "[stage2]\nobjects = []\n"),
            "'stage2.objects': must not be empty",
        ),
        (
            cfg("c8.toml", "friction_objects = []\n"),
            "'friction_objects': must not be empty",
        ),
        (
            cfg("c9.toml", "[stage3]\nseeds = []\n"),
            "'stage3.seeds': must not be empty",
        ),
        (
            cfg("c10.toml", "threads = 0\n"),
            "'threads': 0 is out of range [1, 256]",
        ),
        (
            cfg("c11.toml", "parallel_designs = 1000\n"),
            "'parallel_designs': 1000 is out of range [1, 256]",
        ),
        (
            cfg("c12.toml", "[grid]\npoints = 1000\n"),
            "'grid.points': 1000 is out of range [0, 100]",
        ),
        (
            cfg("c12f.toml", "[fingertips]\nvalues = [0.6, 3.0]\n"),
            "'fingertips.values': 3 is out of range [0.5, 2.5]",
        ),
        (
            cfg("c12g.toml", "[fingertips]\nvalues = [nan]\n"),
            "'fingertips.values': NaN is out of range",
        ),
        (
            cfg("c13.toml", "[stage3.dial]\nsigma = 0.0\n"),
            "stage3.dial.sigma",
        ),
        (
            cfg("c14.toml", "[stage3]\nmppi = { temperature = -1.0 }\n"),
            "stage3.mppi.temperature",
        ),
        (
            cfg("c15.toml", "[stage1]\nsamples = -3\n"),
            "'stage1.samples'",
        ),
        (
            cfg("c16.toml", "[stage1]\nmppi = { samples = 1.5 }\n"),
            "'stage1.mppi.samples'",
        ),
        (cfg("c17.toml", "[stage1]\nparams = [\"kpp\"]\n"), "kpp"),
        // A race look where its test cannot pass: at 4 pairs (4 objects) the signed-rank p is ≥ 0.125.
        (
            cfg(
                "c17r.toml",
                "[confirm]\nobjects = [\"set10:0\", \"set10:1\", \"set10:2\", \"set10:3\", \"set10:4\", \"set10:5\", \"set10:6\", \"set10:7\", \"set10:8\", \"set10:9\"]\nseeds = [500, 501]\n[confirm.race]\nlooks = [4, 8, 16]\nmin_accept = 4\n",
            ),
            "'confirm.race.looks': a look at 4 pairs cannot accept at each look's level 0.0167 (or is below min_accept); the minimal n is 7",
        ),
        (
            cfg(
                "c17s.toml",
                "[confirm]\nobjects = [\"set10:3\", \"set10:4\"]\n",
            ),
            "'confirm.objects' has 2 objects",
        ),
        (
            cfg("c18.toml", "[stage1]\nobjects = [\"ball\"]\n"),
            "unknown object 'ball'",
        ),
        (
            cfg("c19.toml", "friction_objects = [\"cube:edge=0.5\"]\n"),
            "edge = 0.5 m is out of range",
        ),
        (cfg("c20.toml", "bogus = 1\n"), "unknown field `bogus`"),
        (cfg("c21.toml", "evaluator = \"fast\"\n"), "'evaluator'"),
        (cfg("c22.toml", "delta = = 1\n"), "not valid TOML"),
        (
            cfg("c23.toml", "[stage1]\nsteps = 0\n"),
            "'stage1.steps': 0 is out of range [1, 1000000]",
        ),
        (
            cfg(
                "c24.toml",
                "[stage1]\nmppi = { interpolation = \"spline\" }\n",
            ),
            "'stage1.mppi.interpolation'",
        ),
    ];
    let mut cases: Vec<(Vec<String>, &str)> = Vec::new();
    let mut case = |args: &[&str], needle: &'static str| {
        cases.push((args.iter().map(|s| s.to_string()).collect(), needle));
    };
    let o = out_xml.as_str();
    // dexco (no subcommand), params
    case(&["frobnicate"], "unrecognized subcommand 'frobnicate'");
    case(&["params", "extra"], "unexpected argument 'extra'");
    // scene
    case(&["scene", "--object", "cube"], "--out");
    case(
        &["scene", "--out", o, "--param", "tip_fricton=0.5"],
        "tip_fricton",
    );
    case(&["scene", "--out", o, "--param", "kp=900"], "out of range");
    case(&["scene", "--out", o, "--param", "kp=nan"], "'kp' = NaN");
    case(&["scene", "--out", o, "--param", "kp=-inf"], "'kp' = -inf");
    case(&["scene", "--out", o, "--param", "kp"], "kp");
    case(&["scene", "--out", o, "--param", "kp=fast"], "fast");
    case(
        &["scene", "--out", o, "--design", &design_nan],
        "'kp' = NaN",
    );
    case(
        &["scene", "--out", o, "--design", &design_inf],
        "tip_friction",
    );
    case(
        &["scene", "--out", o, "--design", &design_bad],
        "not valid TOML",
    );
    case(&["scene", "--out", o, "--design", &design_json], "kp");
    case(&["scene", "--out", o, "--design", &design_unknown], "thj9");
    case(
        &["scene", "--out", o, "--design", "/no/such/design.toml"],
        "/no/such/design.toml",
    );
    case(
        &["scene", "--out", o, "--object", "ball"],
        "unknown object 'ball'",
    );
    case(&["scene", "--out", o, "--object", "set10:10"], "set10:10");
    case(
        &["scene", "--out", o, "--object", "cube:edge=0.5"],
        "edge = 0.5 m is out of range [0.02, 0.1]",
    );
    case(
        &["scene", "--out", o, "--object", "cube:radius=0.03"],
        "unknown key 'radius' for a cube",
    );
    case(
        &["scene", "--out", o, "--object", "cylinder:mass=0.01"],
        "mass = 0.01 kg is out of range",
    );
    case(
        &["scene", "--out", o, "--object", "prism:friction=2"],
        "friction = 2 is out of range",
    );
    case(
        &["scene", "--out", o, "--object", "prism:height=nan"],
        "height = NaN",
    );
    case(
        &["scene", "--out", o, "--object", "cube:edge=0.05,edge=0.06"],
        "'edge' is given twice",
    );
    case(
        &["scene", "--out", o, "--object", "cube:edge"],
        "'edge' is not key=value",
    );
    case(
        &["scene", "--out", o, "--object", "cube:edge=wide"],
        "'wide' is not a number",
    );
    case(
        &["scene", "--out", o, "--preset", "fast"],
        "invalid value 'fast'",
    );
    case(&["scene", "--out", &blocked], "cannot create");
    // evaluate (all rejected before any episode runs)
    case(
        &["evaluate", "--episodes", "0"],
        "--episodes 0 is out of range",
    );
    case(&["evaluate", "--episodes", "-1"], "--episodes");
    case(
        &["evaluate", "--episodes", "100000"],
        "--episodes 100000 is out of range",
    );
    case(&["evaluate", "--seed", "-1"], "--seed");
    case(
        &["evaluate", "--set", "mppi.horizon=0"],
        "'mppi.horizon': 0 is out of range",
    );
    case(&["evaluate", "--set", "mppi.sigma=nan"], "'mppi.sigma'");
    case(
        &["evaluate", "--set", "reward.w_goal=inf"],
        "'reward.w_goal'",
    );
    case(&["evaluate", "--set", "episode.steps=0"], "'episode.steps'");
    case(&["evaluate", "--set", "threads=0"], "'threads'");
    case(
        &["evaluate", "--set", "dial.nodes=0", "--controller", "dial"],
        "'dial.nodes'",
    );
    case(&["evaluate", "--set", "mppi.samplez=3"], "unknown key");
    case(&["evaluate", "--set", "mppi.samples"], "expected key=value");
    case(
        &["evaluate", "--set", "mppi.interpolation=spline"],
        "mppi.interpolation",
    );
    case(
        &["evaluate", "--objects", "set11"],
        "unknown object set 'set11'",
    );
    case(&["evaluate", "--objects", ""], "unknown object set ''");
    case(&["evaluate", "--object", ""], "unknown object ''");
    case(
        &["evaluate", "--object", "cube", "--objects", "set10"],
        "cannot be used with",
    );
    case(&["evaluate", "--controller", "pid"], "invalid value 'pid'");
    case(&["evaluate", "--param", "mass_scale=0"], "mass_scale");
    case(
        &[
            "evaluate",
            "--out",
            &blocked_json,
            "--set",
            "episode.steps=1",
        ],
        "cannot create",
    );
    let folder = t.to_str().unwrap();
    case(
        &["evaluate", "--out", folder, "--set", "episode.steps=1"],
        "it is a folder",
    );
    // codesign
    case(
        &["codesign", "--preset", "slow", "--out", &blocked],
        "preset 'slow'",
    );
    case(
        &["codesign", "--config", "/no/such.toml", "--out", &blocked],
        "/no/such.toml",
    );
    case(&["codesign", "--out", &blocked], "cannot create");
    case(
        &["codesign", "--out", &corrupt],
        "is not a dexco run store (file is not a database)",
    );
    case(
        &["codesign", "--out", &foreign],
        "is not a dexco run store (it holds a table 'photos')",
    );
    case(
        &["codesign", "--out", &truncated],
        "is not a dexco run store",
    );
    case(&["codesign"], "--out");
    // report
    case(&["report", &no_store], "not a codesign run directory");
    case(&["report", &corrupt], "is not a dexco run store");
    case(&["report", &foreign], "is not a dexco run store");
    case(
        &["report", &other_version],
        "stored config does not parse with this dexco version",
    );
    case(&["report", "/no/such/dir"], "/no/such/dir");
    // bench
    case(&["bench", "--repeats", "0"], "--repeats 0 is out of range");
    case(&["bench", "--set", "mppi.knots=-1"], "mppi.knots");
    case(
        &[
            "bench",
            "--info-per-cpu",
            "/no/such/dir",
            "--info-seeds",
            "0",
        ],
        "--info-seeds 0 is out of range",
    );
    for (path, needle) in &configs {
        cases.push((
            [
                "codesign",
                "--config",
                path.as_str(),
                "--out",
                blocked.as_str(),
            ]
            .map(String::from)
            .to_vec(),
            needle,
        ));
    }
    let mut failures = Vec::new();
    for (args, needle) in &cases {
        let argv: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        let (code, out, err) = dexco(&argv);
        let one_line = err.trim().lines().count() == 1;
        if code != 2 || !one_line || !err.contains(needle) || err.contains("panicked") {
            failures.push(format!(
                "{argv:?}: exit {code}, stderr {err:?}, stdout {out:?}"
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
    // The rejected stores are untouched: nothing was written into another program's database.
    let c = rusqlite::Connection::open(Path::new(&foreign).join("runs.sqlite")).unwrap();
    let n: i64 = c
        .query_row(
            "SELECT count(*) FROM sqlite_master WHERE type = 'table'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(n, 1, "the foreign database gained tables");
}

#[test]
fn a_run_directory_in_use_is_refused_naming_the_holder() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let dir_s = dir.to_str().unwrap();
    let mut first = common::dexco_command()
        .args(["codesign", "--preset", "quick", "--out", dir_s])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let lock = dir.join(".lock");
    let pid = first.id().to_string();
    let began = std::time::Instant::now();
    while std::fs::read_to_string(&lock).unwrap_or_default().trim() != pid {
        assert!(
            began.elapsed().as_secs() < 60,
            "the first run never took the lock"
        );
        assert!(
            first.try_wait().unwrap().is_none(),
            "the first run ended early"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let (code, _, err) = dexco(&["codesign", "--preset", "quick", "--out", dir_s]);
    let still_running = first.try_wait().unwrap().is_none();
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(
        still_running,
        "the first run ended before the second was tried"
    );
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("in use by another running codesign") && err.contains(&pid),
        "{err}"
    );
    // Killed, the holder leaves no stale lock: the directory can be taken again.
    let again = dexco::run::DirLock::take(&dir);
    assert!(again.is_ok(), "the lock outlived its holder");
}

/// `evaluate --help` lists every key `--set` accepts with its range, so no setting is hidden.
#[test]
fn evaluate_help_names_every_setting_key() {
    let (code, stdout, _) = dexco(&["evaluate", "--help"]);
    assert_eq!(code, 0);
    let missing: Vec<&str> = dexco::settings::SETTINGS
        .iter()
        .filter(|s| {
            let range = s.range.map(|(lo, hi)| format!("[{lo}, {hi}]"));
            !stdout.lines().any(|l| {
                l.trim_start().starts_with(&format!("{} ", s.key))
                    && range.as_ref().is_none_or(|r| l.contains(r.as_str()))
            })
        })
        .map(|s| s.key)
        .collect();
    assert!(missing.is_empty(), "not in `evaluate --help`: {missing:?}");
}

/// An unknown `--set` key is bad input: exit code 2, one line naming the known keys.
#[test]
fn an_unknown_setting_key_names_the_known_ones() {
    let (code, _, err) = dexco(&["evaluate", "--set", "mppi.samplez=3"]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("setting 'mppi.samplez': unknown key; known keys: mppi.samples,")
            && dexco::settings::setting_keys().all(|k| err.contains(k)),
        "{err}"
    );
}

#[test]
fn bad_input_gets_one_line_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.xml");
    let out = out.to_str().unwrap();
    let bad_toml = dir.path().join("bad.toml");
    std::fs::write(&bad_toml, "kp = = 3\n").unwrap();
    let range_toml = dir.path().join("range.toml");
    std::fs::write(&range_toml, "kp = 900\n").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["scene", "--out", out, "--param", "tip_fricton=0.5"],
            "tip_fricton",
        ),
        (
            vec!["scene", "--out", out, "--param", "kp=900"],
            "out of range",
        ),
        (
            vec![
                "scene",
                "--out",
                out,
                "--design",
                bad_toml.to_str().unwrap(),
            ],
            "not valid TOML",
        ),
        (
            vec![
                "scene",
                "--out",
                out,
                "--design",
                range_toml.to_str().unwrap(),
            ],
            "'kp' = 900",
        ),
        (
            vec!["scene", "--out", out, "--design", "/no/such/design.toml"],
            "/no/such/design.toml",
        ),
        (
            vec!["scene", "--out", out, "--object", "ball"],
            "unknown object 'ball'",
        ),
    ];
    for (args, needle) in cases {
        let (code, _, err) = dexco(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// A stored row another program wrote badly is one line naming the row (its search, step and what does not read)
/// and exit code 2: never read as the baseline hand or as no values. On copies of a committed run.
#[test]
fn a_corrupt_stored_row_gets_one_line_naming_it_and_exit_code_2() {
    let tmp = tempfile::tempdir().unwrap();
    let committed =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("results/study-2026-12-15/runs.sqlite");
    let edited = |name: &str, sql: &str| {
        run_dir(tmp.path(), name, |p| {
            std::fs::copy(&committed, p).unwrap();
            let c = rusqlite::Connection::open(p).unwrap();
            assert_eq!(c.execute(sql, []).unwrap(), 1, "{sql}");
        })
    };
    let design = edited(
        "design",
        r#"UPDATE evaluations SET design = '{"kp": 10.0, "foo": 1.0}' WHERE search = 'stage1/baseline' AND step = 0"#,
    );
    let pairs = edited(
        "pairs",
        r#"UPDATE evaluations SET pair_values = '[{"object": "set10:0", "rotation": 1.0}]' WHERE search = 'stage1/joint_damping' AND step = 3"#,
    );
    for (args, needle) in [
        (
            vec!["report", design.as_str()],
            "corrupt row: search stage1/baseline, step 0 (evaluation 1): stored design: unknown design parameter 'foo'",
        ),
        (
            vec!["report", pairs.as_str()],
            "corrupt row: search stage1/joint_damping, step 3 (evaluation 27): stored pair values: missing field `seed`",
        ),
    ] {
        let (code, _, err) = dexco(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
