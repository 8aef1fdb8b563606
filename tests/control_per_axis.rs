//! Per-axis mode with 6-D parameters: two axes pressing with different laws'
//! parameters reach their own setpoints; an unselected axis gets no correction.

use forcegate::control::{ControlConfig, ControlInput, Controller};
use forcegate::sim::plant::{Plant, PlantParams};

#[test]
fn x_and_z_press_with_their_own_force_setpoints() {
    let cfg: ControlConfig = toml::from_str(
        r#"
        law = "explicit_i"
        axes = [true, false, true, false, false, false]
        [explicit_i]
        ki = 0.05
        force = 30.0
        [per_axis.X.explicit_i]
        ki = 0.1
        force = 10.0
        "#,
    )
    .unwrap();
    let dt = 0.012;
    let mut c = Controller::new(&cfg, dt).unwrap();
    let p = PlantParams::default();
    let mut plants = [
        Plant::new(p, 0.0).unwrap(),
        Plant::new(p, 0.0).unwrap(),
        Plant::new(p, 0.0).unwrap(),
    ];
    // Springs of 82 N/mm, 1 mm away along +X and +Z (the pressing direction of axis i is +e_i).
    let c_e = 82.0;
    let force = |x: f64| if x > 1.0 { c_e * (x - 1.0) } else { 0.0 };
    let mut pos = [0.0; 3];
    let mut last = [0.0; 6];
    for k in 0..2500 {
        let reaction = [
            -force(pos[0]),
            -force(pos[1]),
            -force(pos[2]),
            0.0,
            0.0,
            0.0,
        ];
        let out = c.step(&ControlInput {
            t: k as f64 * dt,
            dt,
            reaction_base: reaction,
            contact_force: 0.0,
            actual_offset: [pos[0], pos[1], pos[2], 0.0, 0.0, 0.0],
            force_usable: true,
            external_setpoint: None,
        });
        last = out.correction;
        for i in 0..3 {
            pos[i] = plants[i].step(out.correction[i]);
        }
    }
    assert!(
        (force(pos[0]) - 10.0).abs() < 0.05,
        "X presses {}",
        force(pos[0])
    );
    assert!(
        (force(pos[2]) - 30.0).abs() < 0.15,
        "Z presses {}",
        force(pos[2])
    );
    assert_eq!(last[1], 0.0, "unselected Y gets no correction");
}

#[test]
fn per_axis_errors_name_the_axis_and_need_per_axis_mode() {
    let bad: ControlConfig = toml::from_str(
        "law = \"damping\"\naxes = [false, false, true, false, false, false]\n[per_axis.Z.damping]\nd = -1.0\nvelocity = 5.0\n",
    )
    .unwrap();
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("control.per_axis.Z") && e.contains("damping.d"),
        "{e}"
    );
    let no_axes: ControlConfig =
        toml::from_str("law = \"damping\"\n[per_axis.Z.damping]\nd = 5.0\n").unwrap();
    assert!(
        no_axes
            .validate()
            .unwrap_err()
            .to_string()
            .contains("control.axes")
    );
    let bad_name: ControlConfig =
        toml::from_str("law = \"damping\"\naxes = [true, false, false, false, false, false]\n[per_axis.Q.damping]\nd = 5.0\n").unwrap();
    assert!(bad_name.validate().is_err());
}
