//! Issue 18, tool load: `forcegate identify-payload --lockstep` on the simulated cell
//! of `rsi_configs/scenarios/payload.toml` (a 2.5 kg tool, centre of gravity
//! [4, −6, 85] mm in the sensor frame, a sensor offset and noise) finds the mass
//! within 2 % and the centre of gravity within 2 mm; with its snippet applied the
//! compensated force stays within 1 N while the tool tilts 30° in free space.
//! Deterministic (seeded noise, lockstep).

use std::path::PathBuf;
use std::process::Command;

use forcegate::config::GatewayConfig;
use forcegate::ft::processing::OrientationSource;
use forcegate::sim::payload::check_tilt;
use forcegate::sim::scenario::Scenario;

const MASS: f64 = 2.5;
const COG: [f64; 3] = [4.0, -6.0, 85.0];

fn scenario_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("rsi_configs/scenarios/payload.toml")
}

fn scenario() -> Scenario {
    Scenario::load(&scenario_path(), &[]).unwrap()
}

/// The gateway of the scenario, but knowing nothing of the load: no tool load, no
/// bias, the orientation fixed (the default) — what the snippet must change.
fn unknowing(s: &Scenario) -> GatewayConfig {
    let mut gw = s.gateway_config();
    gw.sensor.processing.tool_load = Default::default();
    gw.sensor.processing.tare.bias = [0.0; 6];
    gw.sensor.processing.orientation = OrientationSource::Fixed;
    gw
}

/// Applies the printed snippet the way a user merges it into `[sensor.processing]`.
fn apply(gw: &mut GatewayConfig, snippet: &str) {
    let doc: toml::Table = toml::from_str(snippet).expect("the snippet is TOML");
    let sp = &doc["sensor"]["processing"];
    let p = &mut gw.sensor.processing;
    p.orientation = sp["orientation"].clone().try_into().unwrap();
    p.tool_load = sp["tool_load"].clone().try_into().unwrap();
    p.tare.bias = sp["tare"]["bias"].clone().try_into().unwrap();
}

#[test]
fn identify_payload_finds_mass_and_centre_of_gravity_and_compensates_a_30_degree_tilt() {
    let out = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .args(["identify-payload", "--lockstep"])
        .arg(scenario_path())
        .arg("--json")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let p = &json["payload"];
    let mass = p["mass"].as_f64().unwrap();
    assert!((mass - MASS).abs() / MASS < 0.02, "mass {mass} kg: {json}");
    for (k, want) in COG.iter().enumerate() {
        let got = p["cog_mm"][k].as_f64().unwrap();
        assert!(
            (got - want).abs() < 2.0,
            "cog[{k}] {got} mm vs {want}: {json}"
        );
    }
    let sigma = p["mass_sigma"].as_f64().unwrap();
    assert!(sigma > 0.0 && sigma < 0.05, "σ_m {sigma}: {json}");
    assert!(p["orientations"].as_u64().unwrap() >= 6, "{json}");
    let snippet = json["snippet"].as_str().unwrap();

    let s = scenario();
    // Without the snippet the 2.5 kg tool reads its weight as force (~24.5 N):
    // the check below can fail.
    let gw = unknowing(&s);
    let before = check_tilt(&s, &gw, 30.0).unwrap();
    assert!(before.max_force > 20.0, "{before:?}");
    // With the load but the orientation fixed at the start pose's, a 30° tilt leaks
    // 2·m·g·sin(15°) ≈ 12.7 N.
    let mut fixed = gw.clone();
    apply(&mut fixed, snippet);
    fixed.sensor.processing.orientation = OrientationSource::Fixed;
    let [_, _, _, a, b, c] = s.robot.start_pose;
    fixed.sensor.processing.fixed_abc = [a, b, c];
    let leaked = check_tilt(&s, &fixed, 30.0).unwrap();
    assert!(leaked.max_force > 5.0, "{leaked:?}");
    // The snippet as printed: within 1 N throughout the tilts.
    let mut gw = gw;
    apply(&mut gw, snippet);
    assert_eq!(gw.sensor.processing.orientation, OrientationSource::Robot);
    let after = check_tilt(&s, &gw, 30.0).unwrap();
    eprintln!("no load: {before:?}\nfixed orientation: {leaked:?}\nsnippet: {after:?}");
    assert!(after.max_tilt > 29.9, "{after:?}");
    assert!(after.max_force < 1.0, "{after:?}");
}

#[test]
fn too_small_a_tilt_budget_is_refused_naming_the_key() {
    let out = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .args(["identify-payload", "--lockstep"])
        .arg(scenario_path())
        .args(["--tilt", "40"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("control.limits.max_rotation = 35"),
        "{stderr}"
    );
}
