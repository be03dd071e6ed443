//! Hostile scenario files: `ScenarioSpec::from_toml` then `Scenario::build` on arbitrary text,
//! on the built-in spec's TOML with tokens spliced in, and on specs whose numbers are replaced by
//! extreme values. Reading and building must return `Ok` or a one-line error naming the field,
//! never panic, and never lay out more than the limits allow (a 10^12 m row (a vertex every 2 m), a plant every
//! 10^-300 m, 10^18 terrain bumps were each an allocation that aborted the process; a negative
//! or NaN bump extent was a panic in the random range).
//!
//! Longer runs: `PROPTEST_CASES=20000 cargo test --release -p vigna-domain --test hostile`.

use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use vigna_domain::scenario::{
    MAX_BOUNDARY_VERTICES, MAX_SCENARIO_BYTES, MAX_TERRAIN_BUMPS, ScenarioError,
};
use vigna_domain::{Scenario, ScenarioSpec};

fn barolo_toml() -> String {
    ScenarioSpec::barolo().to_toml()
}

/// Reads and builds; checks the error's shape. Returns whether it built.
fn read_and_build(text: &str) -> Result<bool, TestCaseError> {
    let spec = match ScenarioSpec::from_toml(text) {
        Ok(s) => s,
        Err(e) => {
            let t = e.to_string();
            prop_assert!(t.starts_with("scenario: ") && !t.contains('\n'), "{t:?}");
            return Ok(false);
        }
    };
    build(spec)
}

fn build(spec: ScenarioSpec) -> Result<bool, TestCaseError> {
    match Scenario::build(spec) {
        Ok(s) => {
            let plants: usize = s.rows.iter().map(|r| r.plants.len()).sum();
            prop_assert!(plants as f64 <= vigna_domain::scenario::MAX_PLANTS);
            let _ = s.ground(0.0, 0.0);
            Ok(true)
        }
        Err(e) => {
            let t = e.to_string();
            prop_assert!(t.starts_with("scenario: ") && !t.contains('\n'), "{t:?}");
            Ok(false)
        }
    }
}

fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("1e300".to_string()),
        Just("1e-300".to_string()),
        Just("18446744073709551615".to_string()),
        Just("9223372036854775807".to_string()),
        Just("\"".to_string()),
        Just("[".to_string()),
        Just("]".to_string()),
        Just("=".to_string()),
        Just("\n".to_string()),
        Just("[rows]\n".to_string()),
        Just("[terrain]\n".to_string()),
        Just("[[boundary]]\n".to_string()),
        "\\PC{0,8}",
    ]
}

fn splice(text: &str, at: usize, token: &str, cut: usize) -> String {
    let chars: Vec<char> = text.chars().collect();
    let p = at % (chars.len() + 1);
    let end = (p + cut).min(chars.len());
    let mut out: String = chars[..p].iter().collect();
    out.push_str(token);
    out.extend(&chars[end..]);
    out
}

fn extreme() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-1.0),
        Just(1e-300),
        Just(1e300),
        Just(-1e300),
        Just(f64::MAX),
        -1e4f64..1e4,
    ]
}

#[test]
fn the_built_in_spec_round_trips_and_builds() {
    let spec = ScenarioSpec::from_toml(&barolo_toml()).unwrap();
    assert_eq!(spec, ScenarioSpec::barolo());
    Scenario::build(spec).unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 300,
        // Integration tests have no lib.rs beside them: keep failures next to this file.
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("proptest-regressions"))),
        ..ProptestConfig::default()
    })]

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,300}") {
        read_and_build(&text)?;
    }

    #[test]
    fn spliced_built_in_toml_never_panics(edits in proptest::collection::vec((any::<usize>(), token(), 0usize..6), 1..4)) {
        let mut text = barolo_toml();
        for (at, t, cut) in &edits {
            text = splice(&text, *at, t, *cut);
        }
        read_and_build(&text)?;
    }

    /// One or more numbers of the built-in spec set to extreme values.
    #[test]
    fn extreme_numbers_never_panic(
        picks in proptest::collection::vec((0usize..19, extreme()), 1..4),
        count in prop_oneof![Just(0usize), Just(1), Just(10_000), Just(10_001), Just(usize::MAX), 1usize..40],
        bumps in prop_oneof![Just(0usize), Just(MAX_TERRAIN_BUMPS), Just(MAX_TERRAIN_BUMPS + 1), Just(usize::MAX), 0usize..20],
    ) {
        let mut s = ScenarioSpec::barolo();
        s.rows.count = count;
        s.terrain.bumps = bumps;
        for (which, v) in picks {
            match which {
                0 => s.origin.lat_deg = v,
                1 => s.origin.lon_deg = v,
                2 => s.origin.alt_m = v,
                3 => s.boundary[0][0] = v,
                4 => s.rows.length_m = v,
                5 => s.rows.spacing_m = v,
                6 => s.rows.direction_deg = v,
                7 => s.rows.center[0] = v,
                8 => s.rows.bow_m = v,
                9 => s.rows.plant_spacing_m = v,
                10 => s.rows.missing_fraction = v,
                11 => s.rows.canopy.width_m = v,
                12 => s.rows.canopy.top_m = v,
                13 => s.terrain.base_m = v,
                14 => s.terrain.slope_east = v,
                15 => s.terrain.bump_amplitude_m = v,
                16 => s.terrain.bump_radius_m = v,
                17 => s.terrain.extent_m = v,
                _ => s.home[0] = v,
            }
        }
        build(s)?;
    }
}

fn field_of(spec: ScenarioSpec) -> &'static str {
    match Scenario::build(spec) {
        Err(ScenarioError::Invalid { field, .. }) => field,
        other => panic!("expected an invalid field, got {other:?}"),
    }
}

#[test]
fn regressions_each_name_their_field() {
    // Each of these aborted (allocation) or panicked before the checks.
    // Rows far outside the parcel are refused before their layout: a 10^12 m row was a
    // centre-line vertex every 2 m, allocated before the check.
    let mut s = ScenarioSpec::barolo();
    s.rows.length_m = 1e12;
    assert!(matches!(
        Scenario::build(s),
        Err(ScenarioError::RowOutside { row: 0, .. })
    ));
    let mut s = ScenarioSpec::barolo();
    s.rows.plant_spacing_m = 1e-300;
    assert_eq!(field_of(s), "rows.plant_spacing_m");
    let mut s = ScenarioSpec::barolo();
    s.rows.count = 10_000;
    s.rows.spacing_m = 1e9;
    assert!(matches!(
        Scenario::build(s),
        Err(ScenarioError::RowOutside { .. })
    ));
    let mut s = ScenarioSpec::barolo();
    s.terrain.bumps = usize::MAX;
    assert_eq!(field_of(s), "terrain.bumps");
    for bad in [-1.0, f64::NAN, f64::INFINITY, 1e308] {
        let mut s = ScenarioSpec::barolo();
        s.terrain.extent_m = bad;
        assert_eq!(field_of(s), "terrain.extent_m", "{bad}");
    }
    let mut s = ScenarioSpec::barolo();
    s.terrain.slope_east = f64::NAN;
    assert_eq!(field_of(s), "terrain.slope_east");
    let mut s = ScenarioSpec::barolo();
    s.boundary = vec![[44.6, 7.9]; MAX_BOUNDARY_VERTICES + 1];
    assert_eq!(field_of(s), "boundary");
    // A parcel across half a continent: the coordinator's prior map would sample its terrain
    // every 2 m (10^13 heights, an abort).
    let mut s = ScenarioSpec::barolo();
    s.boundary = vec![[40.0, 0.0], [40.0, 20.0], [50.0, 20.0], [50.0, 0.0]];
    assert_eq!(field_of(s), "boundary");
}

#[test]
fn an_oversized_scenario_file_names_the_limit() {
    let mut text = barolo_toml();
    text.push_str(&"#".repeat(MAX_SCENARIO_BYTES));
    let e = ScenarioSpec::from_toml(&text).unwrap_err();
    assert_eq!(
        e,
        ScenarioError::TooLarge {
            len: text.len(),
            max: MAX_SCENARIO_BYTES
        }
    );
    assert!(e.to_string().contains(&MAX_SCENARIO_BYTES.to_string()));
}
