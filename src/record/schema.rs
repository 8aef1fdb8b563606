//! The topics of a recording and their JSON Schemas (schema encoding
//! `jsonschema`, message encoding `json`), inlined — Foxglove resolves no
//! `$ref` — and matching the structs of [`message`](super::message) field for
//! field (a unit test checks every message against its schema).
//!
//! [`SCHEMA_VERSION`] is written into every channel's metadata and the file's
//! `forcegate` metadata record; a reader meeting a higher version reads the
//! fields it knows and warns.

use serde_json::{Value, json};

/// Version of the topic/schema layout below. Bump it when a field changes
/// meaning or a required field is added.
pub const SCHEMA_VERSION: u32 = 1;

/// One topic: its name, schema name and schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// MCAP channel topic.
    pub topic: &'static str,
    /// MCAP schema name.
    pub schema: &'static str,
}

/// `/rsi/state`.
pub const RSI_STATE: Topic = Topic {
    topic: "/rsi/state",
    schema: "forcegate.RsiState",
};
/// `/rsi/correction`.
pub const RSI_CORRECTION: Topic = Topic {
    topic: "/rsi/correction",
    schema: "forcegate.RsiCorrection",
};
/// `/ft/wrench`.
pub const FT_WRENCH: Topic = Topic {
    topic: "/ft/wrench",
    schema: "forcegate.WrenchStamped",
};
/// `/control/state`.
pub const CONTROL_STATE: Topic = Topic {
    topic: "/control/state",
    schema: "forcegate.ControlState",
};
/// `/gateway/timing`.
pub const GATEWAY_TIMING: Topic = Topic {
    topic: "/gateway/timing",
    schema: "forcegate.GatewayTiming",
};
/// `/gateway/log`.
pub const GATEWAY_LOG: Topic = Topic {
    topic: "/gateway/log",
    schema: "foxglove.Log",
};

/// Every topic, in channel order.
pub const TOPICS: [Topic; 6] = [
    RSI_STATE,
    RSI_CORRECTION,
    FT_WRENCH,
    CONTROL_STATE,
    GATEWAY_TIMING,
    GATEWAY_LOG,
];

fn time(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": { "type": "integer", "minimum": 0 },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
        },
        "required": ["sec", "nsec"]
    })
}

fn header(frame: &str) -> Value {
    json!({
        "type": "object",
        "description": format!("Acquisition time (= MCAP log_time) and frame ({frame})"),
        "properties": {
            "stamp": time("Acquisition time, Unix epoch"),
            "frame_id": { "type": "string" }
        },
        "required": ["stamp", "frame_id"]
    })
}

fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn integer(description: &str) -> Value {
    json!({ "type": "integer", "minimum": 0, "description": description })
}

fn boolean(description: &str) -> Value {
    json!({ "type": "boolean", "description": description })
}

fn string(description: &str) -> Value {
    json!({ "type": "string", "description": description })
}

fn one_of(description: &str, values: &[&str]) -> Value {
    json!({ "type": "string", "enum": values, "description": description })
}

fn object(description: &str, keys: &[(&str, &str)], unit: &str) -> Value {
    let mut props = serde_json::Map::new();
    for (k, d) in keys {
        props.insert((*k).into(), number(&format!("{d}, {unit}")));
    }
    let required: Vec<&str> = keys.iter().map(|(k, _)| *k).collect();
    json!({
        "type": "object",
        "description": description,
        "properties": props,
        "required": required
    })
}

fn pose(description: &str) -> Value {
    object(
        description,
        &[
            ("x", "X, mm"),
            ("y", "Y, mm"),
            ("z", "Z, mm"),
            ("a", "A, deg"),
            ("b", "B, deg"),
            ("c", "C, deg"),
        ],
        "KUKA order",
    )
}

fn axes(description: &str) -> Value {
    let names = ["a1", "a2", "a3", "a4", "a5", "a6"];
    let keys: Vec<(&str, &str)> = names.iter().map(|n| (*n, "axis angle")).collect();
    object(description, &keys, "deg")
}

fn vector(description: &str, unit: &str) -> Value {
    object(description, &[("x", "x"), ("y", "y"), ("z", "z")], unit)
}

fn wrench_value(description: &str) -> Value {
    json!({
        "type": "object",
        "description": description,
        "properties": {
            "force": vector("Force", "N"),
            "torque": vector("Torque", "N·m")
        },
        "required": ["force", "torque"]
    })
}

fn identified(description: &str, unit: &str) -> Value {
    json!({
        "type": "object",
        "description": description,
        "properties": {
            "status": one_of("identified (the data support it now), held (the last value they supported) or not identified", &["identified", "held", "not identified"]),
            "value": number(&format!("The estimate, {unit}")),
            "std": number(&format!("One standard deviation, {unit}")),
            "held_since": number("Held: robot time the data last supported it, s of the session")
        },
        "required": ["status"]
    })
}

fn identification() -> Value {
    json!({
        "type": "object",
        "description": "The online identification of the cell after this cycle",
        "properties": {
            "t_rob": identified("T_Rob, the robot's lag", "s"),
            "t_d": identified("T_d, the robot's dead time", "s"),
            "c_e": identified("c_E, the environment stiffness", "N/mm")
        },
        "required": ["t_rob", "t_d", "c_e"]
    })
}

fn top(title: &str, description: &str, props: Value, required: &[&str]) -> Value {
    json!({
        "title": title,
        "description": description,
        "$comment": format!("forcegate recording schema v{SCHEMA_VERSION}"),
        "type": "object",
        "properties": props,
        "required": required
    })
}

const REPLIES: [&str; 4] = ["law", "duplicate", "stale", "provisional"];
const STOPS: [&str; 2] = ["sensor_stale", "force_limit"];

/// The schema of `topic`, as a JSON value.
pub fn schema(topic: Topic) -> Value {
    match topic.schema {
        "forcegate.RsiState" => top(
            topic.schema,
            "What the robot reported in one answered RSI telegram",
            json!({
                "header": header("base"),
                "session": integer("Sessions started so far in the gateway process"),
                "ipoc": integer("The telegram's IPOC"),
                "cycle_index": integer("Controller cycles since the session's first telegram (from the IPOC)"),
                "t": number("Robot time since the session's first telegram, s"),
                "actual": pose("RIst: actual Cartesian pose"),
                "programmed": pose("RSol: programmed Cartesian pose"),
                "axes_actual": axes("AIPos: actual axis angles"),
                "axes_programmed": axes("ASPos: programmed axis angles"),
                "delay": number("Delay D: the controller's late-packet count"),
                "setpoint": number("Run-time setpoint from the configured Tech field"),
                "enabled": boolean("Law switch from the configured Tech field"),
                "reset": boolean("Stop reset from the configured Tech field")
            }),
            &["header", "session", "ipoc", "cycle_index"],
        ),
        "forcegate.RsiCorrection" => top(
            topic.schema,
            "The reply sent for one RSI telegram",
            json!({
                "header": header("base"),
                "session": integer("Session counter"),
                "ipoc": integer("The IPOC echoed"),
                "mode": one_of("Correction mode", &["absolute", "relative"]),
                "reply": one_of("How the telegram was answered", &REPLIES),
                "correction": pose("The correction element's values on the wire, in mode"),
                "absolute": pose("Total correction from the session's start pose"),
                "stop": boolean("RECEIVE Stop = 1"),
                "estr": string("The EStr text sent"),
                "stop_reason": one_of("Why the stop", &STOPS),
                "sent": boolean("The reply left (false: the OS refused it)"),
                "status": json!({
                    "type": "object",
                    "description": "The status for the robot program ([rsi.status]; written to the RECEIVE fields configured there). Absent in recordings before it existed",
                    "properties": {
                        "in_contact": boolean("The law's contact detection says in contact"),
                        "in_tolerance": boolean("The law runs and the force is within rsi.status.tolerance of its target"),
                        "law_active": boolean("The force law is in charge of the correction"),
                        "stop_code": integer("Stop reason code: 0 none, 1 sensor stale, 2 force limit, 3 joint limit, 4 singularity, 5 kinematics, 6 model mismatch, 7 per-axis load limit")
                    },
                    "required": ["in_contact", "in_tolerance", "law_active", "stop_code"]
                })
            }),
            &[
                "header", "session", "ipoc", "mode", "reply", "stop", "estr", "sent",
            ],
        ),
        "forcegate.WrenchStamped" => top(
            topic.schema,
            "One decoded ATI RDT record: calibrated, sensor frame, before the software tare",
            json!({
                "header": header("sensor"),
                "force": vector("Force", "N"),
                "torque": vector("Torque", "N·m"),
                "rdt_sequence": integer("Position in the current request's stream"),
                "ft_sequence": integer("The sensor's internal sample number"),
                "status": integer("Raw status word"),
                "fate": one_of("What the client did with it", &["accepted", "duplicate", "out_of_order", "suspect"]),
                "usable": boolean("A value the cycle may use")
            }),
            &[
                "header",
                "force",
                "torque",
                "rdt_sequence",
                "ft_sequence",
                "status",
                "fate",
                "usable",
            ],
        ),
        "forcegate.ControlState" => top(
            topic.schema,
            "What the force law saw and decided in one cycle",
            json!({
                "header": header("base"),
                "session": integer("Session counter"),
                "ipoc": integer("The IPOC"),
                "law": one_of("The law configured", &["none", "stiffness", "damping", "impedance", "explicit_p", "explicit_i"]),
                "mode": one_of("Contact state", &["free", "contact"]),
                "contact": boolean("In contact (gain switching)"),
                "t": number("Robot time since the session's first telegram, s"),
                "dt": number("Time step the law integrated, s (0: it did not run)"),
                "setpoint": number("Setpoint in effect (X_d mm, Ẋ_d mm/s or F_d N by law)"),
                "target_force": number("The force the law drives to, N (damping d·Ẋ_d, explicit F_d)"),
                "force": number("Pressing force F along the contact direction n, N"),
                "error": number("target_force − force, N"),
                "correction": number("Total correction along n, mm"),
                "position": number("Tool position along n from the session's first pose, mm"),
                "gain_name": string("The gain in use (d_contact, kp, …)"),
                "gain": number("Its value, in the config's unit"),
                "reaction": wrench_value("Processed reaction wrench, base frame"),
                "usable": boolean("The force was usable this cycle"),
                "samples": integer("Sensor samples behind this cycle's force"),
                "saturated": boolean("A correction limit clipped the output"),
                "taring": boolean("Still collecting the start-up tare"),
                "identification": identification(),
                "law_ran": boolean("The law ran this cycle"),
                "enabled": boolean("The law is switched on"),
                "stop_reason": one_of("Why the gateway asks the controller to stop RSI (latched)", &STOPS),
                "stop_cleared": boolean("A latched stop was cleared this cycle")
            }),
            &[
                "header",
                "session",
                "ipoc",
                "law",
                "mode",
                "contact",
                "usable",
                "samples",
                "saturated",
                "taring",
                "law_ran",
                "enabled",
                "stop_cleared",
            ],
        ),
        "forcegate.GatewayTiming" => top(
            topic.schema,
            "Receive-to-send time of one reply",
            json!({
                "header": header("none"),
                "session": integer("Session counter"),
                "ipoc": integer("The IPOC"),
                "turnaround_ns": integer("Receive → send, ns (0 if the reply could not be sent)"),
                "late": boolean("Later than rsi.late_after"),
                "sent": boolean("The reply left"),
                "reply": one_of("How it was answered", &REPLIES),
                "recorder_dropped": {
                    "type": "object",
                    "description": "Records the recorder's rings had no room for, so far",
                    "properties": {
                        "cycles": integer("Cycle records"),
                        "samples": integer("Sensor samples"),
                        "events": integer("Events")
                    },
                    "required": ["cycles", "samples", "events"]
                }
            }),
            &[
                "header",
                "session",
                "ipoc",
                "turnaround_ns",
                "late",
                "sent",
                "reply",
                "recorder_dropped",
            ],
        ),
        _ => log_schema(),
    }
}

/// `foxglove.Log` as Foxglove ships it (without the optional lineage and
/// message-id properties, which its files pull in by `$ref`).
fn log_schema() -> Value {
    let level = |title: &str, v: u8| json!({ "title": title, "const": v });
    json!({
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": time("Timestamp of log message"),
            "level": {
                "title": "foxglove.LogLevel",
                "description": "Log level",
                "oneOf": [
                    level("UNKNOWN", 0), level("DEBUG", 1), level("INFO", 2),
                    level("WARNING", 3), level("ERROR", 4), level("FATAL", 5)
                ]
            },
            "message": { "type": "string", "description": "Log message" },
            "name": { "type": "string", "description": "Process or node name" },
            "file": { "type": "string", "description": "Filename" },
            "line": { "type": "integer", "minimum": 0, "description": "Line number in the file" }
        },
        "required": ["timestamp", "level", "message", "name", "file", "line"]
    })
}

/// The schema text written into the file.
pub fn schema_text(topic: Topic) -> String {
    schema(topic).to_string()
}
