//! The wrench path as the cycle will use it: a TOML section, a tare out of
//! contact with the tool pointing down, then pressing. Values by hand.

use forcegate::ft::Wrench;
use forcegate::ft::processing::{ProcessingConfig, TareAccumulator, WrenchProcessor};

const SECTION: &str = r#"
[sensor_to_tool]
translation = [0, 0, 80]
[tool_load]
mass = 1.5
cog = [0, 0, 60]
[tare]
samples = 4
[low_pass]
time_constant = "0s"
[deadband]
force = 0.2
"#;

#[test]
fn tare_pointing_down_then_press() {
    // `contact_direction` comes from `control.contact_direction`; default pressing down.
    let config: ProcessingConfig = toml::from_str(SECTION).unwrap();
    let mut p = WrenchProcessor::new(&config).unwrap();
    let down = [0.0, 0.0, 180.0];
    // Tool pointing down: sensor z = base −z, so the 1.5 kg weight (14.715 N,
    // base −z) reads along sensor +z; CoG on the axis, no torque. The sensor
    // also has an offset of (0.4, −0.3, 2.0) N, (0.01, 0, −0.02) N·m.
    let offset = [0.4, -0.3, 2.0, 0.01, 0.0, -0.02];
    let weight_z = 1.5 * 9.81;
    let mut acc = TareAccumulator::new();
    for noise in [0.05, -0.05, 0.02, -0.02] {
        let [fx, fy, fz, tx, ty, tz] = offset;
        acc.push(Wrench::from([fx + noise, fy, fz + weight_z, tx, ty, tz]));
    }
    assert_eq!(acc.count(), config.tare.samples);
    p.tare(acc.mean().unwrap(), down).unwrap();

    // Pressing down with 25 N: the surface pushes the tool up (base +z), which
    // is sensor −z. Raw = offset + weight + reaction.
    let [fx, fy, fz, tx, ty, tz] = offset;
    let raw = Wrench::from([fx, fy, fz + weight_z - 25.0, tx, ty, tz]);
    let out = p.process(raw, down, 0.012).unwrap();
    // Deadband 0.2 N shortens the 25 N force to 24.8 N.
    assert!(
        (out.contact_force - 24.8).abs() < 1e-9,
        "{}",
        out.contact_force
    );
    assert!((out.base.force.z - 24.8).abs() < 1e-9);
    // In tool axes the same force points along tool −z.
    assert!((out.tool.force.z + 24.8).abs() < 1e-9);
    // The force acts through the sensor axis; moved 80 mm along the tool z it
    // still has no lever arm: no torque.
    assert!(out.base.torque.norm() < 1e-9);
}
