//! Config parsing and validation: errors name the dotted key.

use forcegate::control::{ControlConfig, Controller, LawKind};

#[derive(serde::Deserialize)]
struct File {
    control: ControlConfig,
}

fn parse(s: &str) -> Result<ControlConfig, String> {
    toml::from_str::<File>(s)
        .map(|f| f.control)
        .map_err(|e| e.to_string())
}

#[test]
fn paper_keys_parse() {
    let c = parse(
        r#"
[control]
law = "stiffness"
contact_direction = [0.0, 0.0, -1.0]
schedule = [{ at = "2s", setpoint = 0.4 }, { at = "4s", setpoint = 1.0, ramp = true }]
[control.stiffness]
c = 128.0
filter_f1 = "200ms"
filter_f2 = "0s"
[control.damping]
d = 5.0
velocity = 10.0
[control.impedance]
m = 10.0
d = 2.0
c = 0.0
[control.explicit_p]
kp = 0.05
force = 50.0
[control.explicit_i]
ki = 0.1
force = 50.0
"#,
    )
    .unwrap();
    assert_eq!(c.law, LawKind::Stiffness);
    assert_eq!(c.stiffness.filter_f1, Some(0.2));
    assert_eq!(c.stiffness.filter_f2, None);
    assert_eq!(c.schedule[1].at, 4.0);
    assert!(Controller::new(&c, 0.012).is_ok());
    // Round trip through the serialised form (check-config prints it).
    let text = toml::to_string(&c).unwrap();
    let back: ControlConfig = toml::from_str(&text).unwrap();
    assert_eq!(back, c);
}

#[test]
fn errors_name_the_key() {
    let c = parse("[control]\nlaw = \"damping\"\n[control.damping]\nd = -1.0\n").unwrap();
    let e = Controller::new(&c, 0.012).unwrap_err().to_string();
    assert_eq!(e, "control.damping.d = -1: must be > 0");
    let c =
        parse("[control]\nlaw = \"stiffness\"\ncontact_direction = [0.0, 0.0, -2.0]\n").unwrap();
    assert!(
        Controller::new(&c, 0.012)
            .unwrap_err()
            .to_string()
            .starts_with("control.contact_direction = 2")
    );
    let c = parse("[control]\nlaw = \"explicit_p\"\n[control.gain_switching]\nforce_on = 1.0\nforce_off = 2.0\n").unwrap();
    assert!(
        Controller::new(&c, 0.012)
            .unwrap_err()
            .to_string()
            .starts_with("control.gain_switching.force_on")
    );
    let c = parse("[control]\nlaw = \"explicit_i\"\nschedule = [{ at = \"2s\", setpoint = 1.0 }, { at = \"1s\", setpoint = 2.0 }]\n").unwrap();
    assert!(
        Controller::new(&c, 0.012)
            .unwrap_err()
            .to_string()
            .starts_with("control.schedule[1].at")
    );
    let c =
        parse("[control]\nlaw = \"impedance\"\n[control.impedance]\nm = 0.0\nd = 0.0\nc = 0.0\n")
            .unwrap();
    assert!(
        Controller::new(&c, 0.012)
            .unwrap_err()
            .to_string()
            .starts_with("control.impedance.c")
    );
    let e = parse("[control]\nlaw = \"damping\"\n[control.damping]\ndamping = 5.0\n").unwrap_err();
    assert!(e.contains("unknown field") && e.contains("damping"), "{e}");
    let e = parse("[control.stiffness]\nfilter_f1 = \"fast\"\n").unwrap_err();
    assert!(e.contains("invalid duration"), "{e}");
}
