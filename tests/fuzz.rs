//! Property-based fuzzing of every user-facing parser: the design file (TOML and JSON), the
//! `name=value` design parameter, the codesign config, the `--set` keys and the object spec. Each runs ≥ 10,000
//! cases of arbitrary text and of text built from the parsers' own vocabulary, and checks that nothing panics,
//! that every error is one non-empty line, and that whatever is accepted is in range.
//!
//! proptest rather than `cargo fuzz`: cargo-fuzz needs a nightly toolchain and a libFuzzer build outside the
//! README's `cargo test --release`; proptest runs in that command, in CI, on stable. The inputs that once broke a
//! parser are kept as fixed cases below (the corpus), so they are checked on every run.

use dexco::design::{Design, Param};
use dexco::pipeline::CodesignConfig;
use dexco::scene::{
    OBJECT_FRICTION_RANGE, OBJECT_MASS_RANGE, OBJECT_SIZE_RANGE, ObjectSpec, Shape,
};
use dexco::settings::{Settings, setting_keys};
use proptest::prelude::*;
use proptest::test_runner::Config;

const CASES: u32 = 10_000;

fn config() -> Config {
    Config {
        cases: CASES,
        failure_persistence: None,
        ..Config::default()
    }
}

/// One error line: non-empty, no newline, no Rust debug noise.
fn one_line(e: &dyn std::fmt::Display) -> Result<(), TestCaseError> {
    let text = e.to_string();
    prop_assert!(!text.trim().is_empty(), "empty error");
    prop_assert!(!text.contains('\n'), "multi-line error: {text:?}");
    prop_assert!(!text.contains("panicked"), "{text}");
    Ok(())
}

fn design_in_range(d: &Design) -> Result<(), TestCaseError> {
    for p in Param::all() {
        let (v, i) = (d.get(p), p.info());
        prop_assert!(
            v.is_finite() && v >= i.lo && v <= i.hi,
            "{p} = {v} accepted"
        );
    }
    Ok(())
}

/// Numbers as users (and mistakes) write them.
fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|x| x.to_string()),
        (-3.0f64..300.0).prop_map(|x| format!("{x}")),
        (0u32..400).prop_map(|x| x.to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e400".to_string()),
        Just("-0".to_string()),
        Just("0x10".to_string()),
        Just("".to_string()),
        "[0-9.eE+-]{1,8}",
    ]
}

fn param_name() -> impl Strategy<Value = String> {
    let names: Vec<String> = Param::all().into_iter().map(|p| p.name()).collect();
    prop_oneof![
        4 => proptest::sample::select(names),
        1 => "[a-z_.]{0,24}",
        1 => "(?s).{0,12}",
        1 => Just("range_expand.thj9".to_string()),
        1 => Just("tip_length_scale.".to_string()),
    ]
}

/// TOML design text from the design's own vocabulary: dotted and quoted keys, tables, odd values.
fn design_toml() -> impl Strategy<Value = String> {
    let line = prop_oneof![
        (param_name(), number()).prop_map(|(k, v)| format!("{k} = {v}")),
        (param_name(), number()).prop_map(|(k, v)| format!("\"{k}\" = {v}")),
        ("[a-z\\\\nt\"]{0,8}", number()).prop_map(|(k, v)| format!("\"{k}\" = {v}")),
        (param_name(), "[a-z \"\\[\\]{}=]{0,10}").prop_map(|(k, v)| format!("{k} = {v}")),
        ("[a-z_]{1,16}", param_name(), number()).prop_map(|(t, k, v)| format!("[{t}]\n{k} = {v}")),
        Just("[range_expand]".to_string()),
        Just("[tip_length_scale]".to_string()),
        "[a-z]{1,6} = \\[[0-9, ]{0,8}\\]",
    ];
    proptest::collection::vec(line, 0..8).prop_map(|lines| lines.join("\n"))
}

fn design_json() -> impl Strategy<Value = String> {
    proptest::collection::vec((param_name(), number()), 0..6).prop_map(|kv| {
        let body: Vec<String> = kv.iter().map(|(k, v)| format!("\"{k}\": {v}")).collect();
        format!("{{{}}}", body.join(", "))
    })
}

fn check_design(text: &str, json: bool) -> Result<(), TestCaseError> {
    match Design::from_text(text, json) {
        Ok(d) => design_in_range(&d),
        Err(e) => one_line(&e),
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn design_files_parse_or_fail_with_one_line(
        toml_text in design_toml(), json_text in design_json(), junk in "(?s).{0,64}"
    ) {
        check_design(&toml_text, false)?;
        check_design(&json_text, true)?;
        check_design(&junk, false)?;
        check_design(&junk, true)?;
    }

    #[test]
    fn design_assignments_parse_or_fail_with_one_line(
        name in param_name(), value in number(), sep in prop_oneof![Just("="), Just(" = "), Just(":"), Just("==")],
        junk in "(?s).{0,40}"
    ) {
        for text in [format!("{name}{sep}{value}"), junk.clone()] {
            match Design::parse_assignment(&text) {
                Ok((p, v)) => {
                    let mut d = Design::baseline();
                    match d.set(p, v) {
                        Ok(()) => design_in_range(&d)?,
                        Err(e) => one_line(&e)?,
                    }
                }
                Err(e) => one_line(&e)?,
            }
        }
    }

    #[test]
    fn settings_keys_parse_or_fail_with_one_line(
        key in prop_oneof![4 => proptest::sample::select(setting_keys().collect::<Vec<_>>()).prop_map(String::from),
                           1 => "(?s).{0,20}"],
        value in prop_oneof![number(), Just("cubic".to_string()), Just("zero".to_string()), "(?s).{0,8}"],
        junk in "(?s).{0,40}"
    ) {
        for text in [format!("{key}={value}"), junk.clone()] {
            let mut s = Settings::default();
            match s.set(&text) {
                // Whatever --set accepts passes the range checks that configs go through.
                Ok(()) => prop_assert!(s.check().is_ok(), "{text}: {:?}", s.check()),
                Err(e) => one_line(&e)?,
            }
        }
    }

    #[test]
    fn object_specs_parse_or_fail_with_one_line(
        shape in prop_oneof![Just("cube"), Just("cylinder"), Just("prism"), Just("set10"), Just("ball"), Just("")],
        entries in proptest::collection::vec(
            (prop_oneof![Just("edge"), Just("radius"), Just("height"), Just("side"), Just("friction"),
                         Just("mass"), Just("colour"), Just("\n"), Just("é")], prop_oneof![number(), "(?s).{0,6}"]),
            0..5),
        sep in prop_oneof![Just(":"), Just("::"), Just(": ")],
        junk in "(?s).{0,40}"
    ) {
        let body: Vec<String> = entries.iter().map(|(k, v)| format!("{k}={v}")).collect();
        for text in [format!("{shape}{sep}{}", body.join(",")), junk.clone()] {
            match ObjectSpec::named(&text) {
                Ok(o) => {
                    let size = |x: f64| (OBJECT_SIZE_RANGE.0..=OBJECT_SIZE_RANGE.1).contains(&x);
                    let sized = match o.shape {
                        Shape::Cube { edge } => size(edge),
                        Shape::Cylinder { radius, height } => size(radius) && size(height),
                        Shape::Prism { side, height } => size(side) && size(height),
                    };
                    prop_assert!(sized, "{text}: {o:?}");
                    prop_assert!((OBJECT_MASS_RANGE.0..=OBJECT_MASS_RANGE.1).contains(&o.mass), "{text}");
                    prop_assert!(
                        (OBJECT_FRICTION_RANGE.0..=OBJECT_FRICTION_RANGE.1).contains(&o.friction), "{text}");
                }
                Err(e) => one_line(&e)?,
            }
        }
    }
}

/// Codesign config text from the config's own keys, tables and values.
fn config_toml() -> impl Strategy<Value = String> {
    let table = prop_oneof![
        Just(""),
        Just("[stage1]"),
        Just("[stage2]"),
        Just("[stage3]"),
        Just("[grid]"),
        Just("[reward]"),
        Just("[stage1.mppi]"),
        Just("[stage3.dial]"),
        Just("[stage3.mppi]"),
        Just("[bogus]"),
    ];
    let key = prop_oneof![
        Just("samples"),
        Just("random_starts"),
        Just("steps"),
        Just("points"),
        Just("delta"),
        Just("threads"),
        Just("parallel_designs"),
        Just("seed"),
        Just("horizon"),
        Just("sigma"),
        Just("temperature"),
        Just("knots"),
        Just("nodes"),
        Just("w_goal"),
        Just("twist_cap"),
        Just("omega_target"),
        Just("objects"),
        Just("seeds"),
        Just("params"),
        Just("evaluator"),
        Just("interpolation"),
        Just("friction_objects"),
        Just("drop_radius"),
        Just("iterations"),
        Just("unknown_key"),
    ];
    let value = prop_oneof![
        number(),
        Just("[]".to_string()),
        Just("[\"cube\"]".to_string()),
        Just("[\"cube:edge=0.06\", \"set10:2\"]".to_string()),
        Just("[\"cube:edge=1\"]".to_string()),
        Just("[0, 1]".to_string()),
        Just("[0.0, 0.0, nan]".to_string()),
        Just("\"paper\"".to_string()),
        Just("\"linear\"".to_string()),
        Just("[\"kp\", \"tip_length_scale.th\"]".to_string()),
        Just("{ samples = 3 }".to_string()),
        "\"[a-z]{0,6}\"",
        "\"(?s)[^\"\\\\]{0,6}\"",
        Just("[\"cube:edge=0.05\\n\"]".to_string()),
        Just("\"pa\\nper\"".to_string()),
    ];
    let line = (table, key, value).prop_map(|(t, k, v)| {
        if t.is_empty() {
            format!("{k} = {v}")
        } else {
            format!("{t}\n{k} = {v}")
        }
    });
    proptest::collection::vec(line, 0..5).prop_map(|l| l.join("\n"))
}

fn check_config(text: &str) -> Result<(), TestCaseError> {
    match CodesignConfig::from_toml_over("quick", text, "fuzz.toml") {
        Ok(c) => {
            // Accepted configs are in range, and their resolved TOML (what config.toml holds) reads back the same.
            prop_assert!(c.check().is_ok());
            let again = CodesignConfig::from_toml_over("quick", &c.to_toml(), "config.toml");
            prop_assert_eq!(again.ok(), Some(c));
        }
        Err(e) => one_line(&e)?,
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn codesign_configs_parse_or_fail_with_one_line(text in config_toml(), junk in "(?s).{0,64}") {
        check_config(&text)?;
        check_config(&junk)?;
    }
}

/// The corpus: inputs that broke a parser once (found by the properties above or by the review), checked every run.
#[test]
fn corpus_of_past_failures() {
    // NaN in a TOML design reached JSON as null and read "expected a number, got null".
    let e = Design::from_text("kp = nan\n", false)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("'kp' = NaN") && e.contains("out of range"),
        "{e}"
    );
    // mppi.control_cost was listed among the keys but rejected as unknown.
    Settings::default().set("mppi.control_cost=1").unwrap();
    // mppi.horizon = 0 in a config divided by zero in the rollout engine.
    let e = CodesignConfig::from_toml_over("quick", "[stage1]\nmppi = { horizon = 0 }", "c.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("stage1.mppi.horizon"), "{e}");
    // A type error in a config did not say where.
    let e = CodesignConfig::from_toml_over("quick", "[stage2]\nsamples = -1", "c.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("'stage2.samples'"), "{e}");
    // Found by the properties: user text with a newline (a quoted TOML key, a value) made a two-line error.
    let errors = [
        Design::parse_assignment("\n").unwrap_err().to_string(),
        Design::from_text("\"k\\np\" = 1", false)
            .unwrap_err()
            .to_string(),
        Settings::default().set("\n").unwrap_err().to_string(),
        Settings::default()
            .set("mppi.sigma=1\n2")
            .unwrap_err()
            .to_string(),
        ObjectSpec::named("\n").unwrap_err().to_string(),
        ObjectSpec::named("cube:ed\nge=0.05")
            .unwrap_err()
            .to_string(),
        CodesignConfig::from_toml_over(
            "quick",
            "[stage3.mppi]\ninterpolation = \"pa\\nper\"",
            "c.toml",
        )
        .unwrap_err()
        .to_string(),
    ];
    for e in errors {
        assert!(!e.contains('\n') && e.contains("\\n"), "{e:?}");
    }
}
